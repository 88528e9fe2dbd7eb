"""The FMU's variables (SPEC §7.3): one table for the modelDescription and the C wrapper.

Every variable of the co-simulation FMU is one :class:`Variable` of :data:`VARIABLES`: its FMI 2.0
name, base type, value reference, causality, variability, start value, unit and the C macro by
which the wrapper (``rptcal_fmu.c``) addresses it. :func:`c_header` writes the macros (value
references, which kind of variable each reference is, start values) into ``rptcal_fmu_vars.h``,
so the C wrapper and ``modelDescription.xml`` cannot disagree.

Value references are numbered from 0 per base type (Real; Integer and Enumeration share the
Integer references; Boolean; String), FMI 2.0 §2.2.7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = ["Variable", "VARIABLES", "MODES", "KINDS", "BASE_TYPES", "LOG_CATEGORIES", "variables",
           "c_header"]

#: The modes of the emulator and their enumeration values (the C API's RPTCAL_PUMP, RPTCAL_TURBINE).
MODES = {"pump": 0, "turbine": 1}
#: Kinds of variable the wrapper tells apart when a value is set (the C macros RPTCAL_FMU_KIND_*).
KINDS = ("input", "parameter", "output", "constant")
#: Base types with their own value-reference range, and the C name of each.
BASE_TYPES = {"Real": "REAL", "Integer": "INTEGER", "Boolean": "BOOLEAN", "String": "STRING"}
#: The log categories of ``fmi2SetDebugLogging`` (``<LogCategories>``), with their descriptions.
LOG_CATEGORIES = {
    "logEvents": "initialisation, reset, release, the samples taken per communication step",
    "logStatusWarning": "calls that return fmi2Warning",
    "logStatusError": "calls that return fmi2Error (always passed to the logger)",
}


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the FMU.

    Parameters
    ----------
    name : str
        FMI name (flat naming convention).
    type : {"Real", "Integer", "Enumeration", "Boolean", "String"}
        FMI type element.
    macro : str
        Suffix of the C macro of its value reference (``RPTCAL_FMU_VR_<macro>``).
    kind : {"input", "parameter", "output", "constant"}
        What it is (sets causality and variability).
    start : float, int, bool or str
        Start value (inputs, parameters, constants) or the value after initialisation (outputs:
        ``initial="exact"``, the emulator's setpoints start at zero).
    unit : str or None
        Unit name of ``<UnitDefinitions>`` (Real variables).
    description : str
        One line for the modelDescription.
    vr : int
        Value reference (numbered per base type by :func:`variables`).
    """

    name: str
    type: str
    macro: str
    kind: str
    start: float | int | bool | str
    unit: str | None = None
    description: str = ""
    vr: int = -1

    @property
    def base_type(self) -> str:
        """The base type whose value references and get/set functions it uses."""
        return "Integer" if self.type == "Enumeration" else self.type

    @property
    def causality(self) -> str:
        """FMI causality."""
        return {"input": "input", "parameter": "parameter", "output": "output",
                "constant": "local"}[self.kind]

    @property
    def variability(self) -> str:
        """FMI variability: parameters fixed; outputs discrete (updated once per sample, in
        ``fmi2DoStep``); Real inputs continuous (the FMI default: any signal may be connected,
        the emulator samples it at the communication points), other inputs discrete; constants
        constant."""
        if self.kind == "input":
            return "continuous" if self.type == "Real" else "discrete"
        return {"parameter": "fixed", "output": "discrete", "constant": "constant"}[self.kind]

    @property
    def initial(self) -> str | None:
        """FMI initial (not given for inputs)."""
        return None if self.kind == "input" else "exact"


def _v(name, type_, macro, kind, start, unit=None, description=""):
    return Variable(name, type_, macro, kind, start, unit, description)


#: The variables in modelDescription order, value references not yet numbered (see :func:`variables`).
_TABLE = (
    _v("omega1", "Real", "OMEGA1", "input", 0.0, "rad/s", "measured speed of runner 1's drivetrain"),
    _v("omega2", "Real", "OMEGA2", "input", 0.0, "rad/s", "measured speed of runner 2's drivetrain"),
    _v("tau_shaft1", "Real", "TAU_SHAFT1", "input", 0.0, "N.m",
       "shaft torque IM 1 -> AF-PMSM 1, positive when the IM drives (used if use_shaft_torque)"),
    _v("tau_shaft2", "Real", "TAU_SHAFT2", "input", 0.0, "N.m",
       "shaft torque IM 2 -> AF-PMSM 2, positive when the IM drives (used if use_shaft_torque)"),
    _v("release", "Boolean", "RELEASE", "input", False, None,
       "true: tau_h = 0 from the next sample on (coast-down test); latched until fmi2Reset"),
    _v("mode", "Enumeration", "MODE", "parameter", 0, None, "operating mode"),
    _v("fallhead", "Real", "FALLHEAD", "parameter", 5.0, "m", "fallhead (delta h)"),
    _v("use_shaft_torque", "Boolean", "USE_SHAFT_TORQUE", "parameter", False, None,
       "pass tau_shaft1, tau_shaft2 to the emulator's load observer"),
    _v("tau_set1", "Real", "TAU_SET1", "output", 0.0, "N.m", "torque setpoint of drive 1"),
    _v("tau_set2", "Real", "TAU_SET2", "output", 0.0, "N.m", "torque setpoint of drive 2"),
    _v("fault", "Integer", "FAULT", "output", 0, None,
       "latched fault code (0 healthy; 1 non-finite, 2 overspeed, 4 outside the limits)"),
    _v("Q", "Real", "Q", "output", 0.0, "m3/s", "flow rate"),
    _v("lambda1", "Real", "LAMBDA1", "output", 0.0, "1", "tip speed ratio of runner 1"),
    _v("lambda2", "Real", "LAMBDA2", "output", 0.0, "1", "tip speed ratio of runner 2"),
    _v("tau_h1", "Real", "TAU_H1", "output", 0.0, "N.m", "hydraulic torque of runner 1 (eq. 3)"),
    _v("tau_h2", "Real", "TAU_H2", "output", 0.0, "N.m", "hydraulic torque of runner 2 (eq. 3)"),
    _v("extrapolated", "Boolean", "EXTRAPOLATED", "output", False, None,
       "the four-quadrant lookup used nodes extended beyond every CFD run (warning state)"),
    _v("inside", "Boolean", "INSIDE", "output", False, None,
       "the operating point is described by the bundle's tables"),
    _v("bundle_sha256", "String", "BUNDLE_SHA256", "constant", "", None,
       "content_sha256 of the parameter bundle compiled into the FMU"),
)


def variables(*, mode: str = "pump", fallhead: float = 5.0, bundle_sha256: str = ""
              ) -> tuple[Variable, ...]:
    """The FMU's variables with value references and the start values of this export.

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Start value of the ``mode`` parameter.
    fallhead : float
        Start value of the ``fallhead`` parameter [m].
    bundle_sha256 : str
        The bundle's ``content_sha256`` (the ``bundle_sha256`` constant).

    Returns
    -------
    tuple of Variable
    """
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: expected 'pump' or 'turbine'")
    if not (math.isfinite(fallhead) and fallhead >= 0.0):
        raise ValueError(f"fallhead = {fallhead!r}: must be a finite number ≥ 0 m")
    start = {"mode": MODES[mode], "fallhead": float(fallhead), "bundle_sha256": bundle_sha256}
    counters = dict.fromkeys(BASE_TYPES, 0)
    out = []
    for v in _TABLE:
        vr = counters[v.base_type]
        counters[v.base_type] += 1
        out.append(replace(v, vr=vr, start=start.get(v.name, v.start)))
    return tuple(out)


#: The variables with the default start values.
VARIABLES = variables()


def _c_double(x: float) -> str:
    return repr(float(x))


def _c_string(s: str) -> str:
    if not all(32 <= ord(c) < 127 and c not in '"\\' for c in s):
        raise ValueError(f"{s!r}: only printable ASCII without quotes or backslashes")
    return f'"{s}"'


def c_header(vs: tuple[Variable, ...], *, guid: str, model_identifier: str) -> str:
    """``rptcal_fmu_vars.h``: the value references, kinds and start values for the C wrapper.

    Parameters
    ----------
    vs : tuple of Variable
        From :func:`variables`.
    guid : str
        The FMU's GUID (checked by ``fmi2Instantiate``).
    model_identifier : str
        The modelIdentifier.

    Returns
    -------
    str
        C99 header text.
    """
    lines = ["/* Generated by rptcal (rptcal/codegen/fmi/variables.py): the FMU's variables. */",
             "#ifndef RPTCAL_FMU_VARS_H", "#define RPTCAL_FMU_VARS_H", "",
             f"#define RPTCAL_FMU_GUID {_c_string(guid)}",
             f"#define RPTCAL_FMU_MODEL_IDENTIFIER {_c_string(model_identifier)}", ""]
    for i, k in enumerate(KINDS):
        lines.append(f"#define RPTCAL_FMU_KIND_{k.upper()} {i}")
    lines.append("")
    for base, cname in BASE_TYPES.items():
        of_type = [v for v in vs if v.base_type == base]
        lines.append(f"#define RPTCAL_FMU_N_{cname} {len(of_type)}")
        for v in of_type:
            lines.append(f"#define RPTCAL_FMU_VR_{v.macro} {v.vr}u  /* {v.name} */")
        kinds = ", ".join(f"RPTCAL_FMU_KIND_{v.kind.upper()}" for v in of_type)
        lines.append(f"#define RPTCAL_FMU_KINDS_{cname} {{{kinds}}}")
        if base == "Real":
            starts = ", ".join(_c_double(v.start) for v in of_type)
        elif base == "String":
            starts = ", ".join(_c_string(str(v.start)) for v in of_type)
        else:
            starts = ", ".join(str(int(v.start)) for v in of_type)
        lines.append(f"#define RPTCAL_FMU_STARTS_{cname} {{{starts}}}")
        names = ", ".join(_c_string(v.name) for v in of_type)
        lines.append(f"#define RPTCAL_FMU_NAMES_{cname} {{{names}}}")
        lines.append("")
    lines += [f"#define RPTCAL_FMU_MODE_{name.upper()} {value}" for name, value in MODES.items()]
    lines += ["", f"#define RPTCAL_FMU_N_LOG_CATEGORIES {len(LOG_CATEGORIES)}",
              f"#define RPTCAL_FMU_LOG_CATEGORIES {{{', '.join(map(_c_string, LOG_CATEGORIES))}}}"]
    lines += ["", "#endif", ""]
    return "\n".join(lines)
