from rptcal.cli import main

main()
