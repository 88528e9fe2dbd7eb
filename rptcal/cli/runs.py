"""``rptcal synth``, ``sweep``, ``report`` and ``pipeline``: data, sets of runs, reports, projects."""

from __future__ import annotations

from pathlib import Path

from rptcal.cli.core import (
    ForceOpt,
    JsonOpt,
    app,
    argument,
    emit_summary,
    guarded,
    option,
    output_option,
    plot_option,
)


@app.command("sweep", help=(
    "Run a grid or a Monte-Carlo set of closed-loop emulations (docs/formats.md) and write one row "
    "per "
    "run. The sweep file (TOML, docs/formats.md) names the bundle, the scenario (or a list) and "
    "optionally the plant (as emulate --plant), paths relative to the sweep file; [grid] maps "
    "scenario keys, dotted for tables (\"pmsm1.kp\", fallhead, \"plant.derivative_filter\", "
    "\"emulator.observer_bandwidth\", \"profile[2].omega1\"), to lists of values (the cartesian "
    "product); [monte_carlo] n, seed draws the emulator's J_a, J_b, alpha, beta from the "
    "bundle's uncertainties ([monte_carlo.std] overrides them; dtc_residual adds a DTC bias "
    "scaled by calibrated_rmse) while the plant stays the truth. Each row: the run's inputs, "
    "status (ok/failed), error and every numeric measure of emulate --json, flattened "
    "(tracking.omega1.rms, inertia.runner1.J_seen, fidelity.worst_overshoot_gap, "
    "timing.us_per_step ...). A failed run is a failed row and the sweep completes. Runs go to "
    "a local process pool (--jobs) or to a Dask distributed cluster (--scheduler), with the "
    "same rows. --plot: the overshoot gap over the grid plane, or the distribution of the "
    "inertia seen. Example: rptcal sweep sweeps/gains.toml -o runs/gains.parquet --jobs 2 "
    "--plot runs/gains.png"))
@guarded
def _sweep(
    sweep_file: argument("Sweep file (TOML).", "SWEEP"),
    output: output_option("Table to write (.parquet or .csv), one row per run."),
    jobs: option("--jobs", "-j", min=1, kind=int | None,
                 help="Worker processes of the local pool [default: the usable cores].") = None,
    scheduler: option("--scheduler", metavar="ADDRESS", kind=str | None,
                      help="Run on a Dask distributed cluster, tcp://HOST:PORT (pip install "
                      "'rptcal[sweep]'); the files must be readable at the same paths on its "
                      "workers.") = None,
    plot: plot_option("the summary figure") = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.sweep import sweep  # lazy import keeps --help fast

    summary = sweep(sweep_file, output=output, jobs=jobs, scheduler=scheduler, plot=plot,
                    force=force)
    if json_out:
        emit_summary(summary)


@app.command("synth", help=(
    "Write the SYNTHETIC reference datasets (simulated, not measured) into OUTDIR: the CFD result "
    "set, the friction staircases, the coast-downs and the DTC map of a model rig with known "
    "parameters (paper Table 2, Fig. 6, 8), the rig file rig.toml and the ground truth "
    "truth.json. The same seed gives identical files. "
    "Example: rptcal synth datasets --seed 0 --force"))
@guarded
def _synth(
    outdir: argument("Output folder.", "OUTDIR"),
    seed: option("--seed", min=0, kind=int, show_default=True,
                 help="Seed of every random stream.") = 0,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.synth import synth  # lazy import keeps --help fast

    result = synth(outdir, seed=seed, force=force)
    if json_out:
        emit_summary({"files": result["files"], "truth": result["truth"]}, outdir)


@app.command("report", help=(
    "Write a self-contained HTML report of a bundle and its emulation runs: the identified "
    "parameters with uncertainties (against the ground truth with --truth), the analogues of the "
    "paper's Fig. 4, 6, 8, 9 and 10, the coast-down fits, the DTC calibration quality, tracking "
    "and inertia of each run, and the provenance (paths relative to the current folder, with "
    "SHA-256). The report is one HTML file, OUTPUT/index.html, with every figure embedded; it "
    "opens offline in any browser and can be mailed alone.\n\n"
    "Example: rptcal report bundles/rig-v0001.h5 build/runs/pump.parquet -o reports/rig"))
@guarded
def _report(
    bundle: argument("The bundle (NAME-vNNNN.h5).", "BUNDLE"),
    runs: argument("Run files of rptcal emulate.", "RUN", list[Path] | None) = None,
    output: output_option("Report folder (receives index.html).") = ...,
    truth: option("--truth", kind=Path | None, help="truth.json of synthetic data: compare the "
                  "identified values with it.") = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.report import report

    summary = report(bundle, runs or [], output=output, truth=truth, force=force)
    if json_out:
        emit_summary(summary)


@app.command("pipeline", help=(
    "Run the main job of a project file: build-tables, fit-friction, identify-inertia and "
    "calibrate-dtc on the named data, the next bundle version, the scenarios and the report. "
    "A stage whose inputs (by SHA-256) and options are unchanged since its last run is skipped, "
    "the report included; --rerun runs every stage again.\n\n"
    "Example: rptcal pipeline datasets/project.toml"))
@guarded
def _pipeline(
    project: argument("The project TOML file.", "PROJECT"),
    json_out: JsonOpt = False,
    rerun: option("--rerun", kind=bool, show_default=True,
                  help="Rerun every stage, even those whose inputs are unchanged.") = False,
    force: option("--force", kind=bool, hidden=True, show_default=True,
                  help="Deprecated name of --rerun.") = False,
) -> None:
    from rptcal.console import warn
    from rptcal.pipeline.run import run_pipeline

    if force:
        warn("pipeline --force is deprecated: it means --rerun (rerun every stage); use --rerun")
    summary = run_pipeline(project, rerun=rerun or force)
    if json_out:
        outs = [summary["bundle"]["path"], *(r["path"] for r in summary["runs"].values()),
                summary["report"]]
        emit_summary(summary, *outs)
    else:
        from rptcal.console import info

        info(f"bundle: {summary['bundle']['path']} (version {summary['bundle']['version']})")
        info(f"report: {summary['report']}")

