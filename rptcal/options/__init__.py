"""The options of every stage command, declared once (issue #15).

:mod:`rptcal.options.spec` declares an option (flag, type, default, unit, help, check);
:mod:`rptcal.options.stages` holds one dataclass per stage command, :mod:`rptcal.options.commands`
one per other command (``bundle build``, ``report``, ``sweep``, ``synth``). The command line
(:mod:`rptcal.cli`), the project file (:mod:`rptcal.pipeline.project`) and the stage functions
(:mod:`rptcal.commands`) all derive from them.
"""

# bound now: the submodule ``spec`` would shadow the function of that name (and the command line
# needs the module anyway)
from rptcal.lazy import lazy_exports
from rptcal.options.spec import Spec, option, spec, specs, validate, values

#: name → the module that defines it (imported when first asked for: ``rptcal emulate`` needs the
#: stage commands' options, not those of ``bundle build``, ``report``, ``sweep`` and ``synth``).
_EXPORTS = {
    **{name: "rptcal.options.commands" for name in ("BundleBuild", "Report", "Sweep", "Synth")},
    **{name: "rptcal.options.stages" for name in (
        "DEFAULT_OMEGA_END", "DEFAULT_SETTLE", "DEFAULT_ZETA_TOL", "ROBUST_LOSSES", "BuildTables",
        "CalibrateDtc", "Emulate", "FitFriction", "IdentifyInertia", "parse_offset")},
}

__all__ = ["Spec", "option", "spec", "specs", "validate", "values", "BuildTables", "FitFriction",
           "IdentifyInertia", "CalibrateDtc", "Emulate", "ROBUST_LOSSES", "DEFAULT_ZETA_TOL",
           "DEFAULT_SETTLE", "DEFAULT_OMEGA_END", "parse_offset", "BundleBuild", "Report", "Sweep",
           "Synth"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
