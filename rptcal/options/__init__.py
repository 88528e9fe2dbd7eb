"""The options of every stage command, declared once (issue #15).

:mod:`rptcal.options.spec` declares an option (flag, type, default, unit, help, check);
:mod:`rptcal.options.stages` holds one dataclass per stage command, :mod:`rptcal.options.commands`
one per other command (``bundle build``, ``report``, ``sweep``, ``synth``). The command line
(:mod:`rptcal.cli`), the project file (:mod:`rptcal.pipeline.project`) and the stage functions
(:mod:`rptcal.commands`) all derive from them.
"""

from rptcal.options.commands import BundleBuild, Report, Sweep, Synth
from rptcal.options.spec import Spec, option, spec, specs, validate, values
from rptcal.options.stages import (
    DEFAULT_OMEGA_END,
    DEFAULT_SETTLE,
    DEFAULT_ZETA_TOL,
    ROBUST_LOSSES,
    BuildTables,
    CalibrateDtc,
    Emulate,
    FitFriction,
    IdentifyInertia,
    parse_offset,
)

__all__ = ["Spec", "option", "spec", "specs", "validate", "values", "BuildTables", "FitFriction",
           "IdentifyInertia", "CalibrateDtc", "Emulate", "ROBUST_LOSSES", "DEFAULT_ZETA_TOL",
           "DEFAULT_SETTLE", "DEFAULT_OMEGA_END", "parse_offset", "BundleBuild", "Report", "Sweep",
           "Synth"]
