"""What a Simulink model of the emulator needs from a bundle's ``.mat`` export (issue #17).

:func:`catalogue` lists, from the variables of an exported ``.mat`` (:func:`rptcal.bundle.export.
mat_variables`), every lookup table the runtime uses, with its breakpoints, units, description and
the interpolation and extrapolation that make a Simulink n-D Lookup Table block compute what
rptcal's runtime computes (:mod:`rptcal.runtime.rpt`, :mod:`rptcal.runtime.rpt4q`,
:mod:`rptcal.runtime.correction`), and the scalar parameters with their units.
:mod:`rptcal.bundle.matlab_init` writes them as a MATLAB script.

=========================  ====================================  =========  ==================
table                      breakpoints (rows, columns)           extrap.    remark
=========================  ====================================  =========  ==================
``Ch``, ``eta``            ζ, λ_i (``Ch_filled``, ``eta_filled``)  Clip      after the λ clamp
``lambda_min/max``         ζ (:func:`usable_limits`)              Clip      the usable λ range
``WH``, ``WB``             ψ, x                                   Clip      four-quadrant
friction ``tau*``          ω                                      Linear    odd if ω ≥ 0 only
DTC ``tau_setpoint``       τ_target, ω                            Linear    odd if ω ≥ 0 only
=========================  ====================================  =========  ==================

*Odd*: a table measured in one direction of rotation only is continued into the other by its
symmetry, as the runtime does: friction ``τ_f(−ω) = −τ_f(ω)`` (0 at ω = 0), the DTC map
``τ̂*(τ, −ω) = −τ̂*(−τ, ω)``. A Simulink model must do the mirroring around the lookup block.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rptcal.bundle.layout import FRICTION_TABLES

__all__ = ["Axis", "Lookup", "Parameter", "INTERP", "usable_limits", "simulink_unit",
           "mat_shape", "catalogue"]

#: The interpolation of every table (Simulink's name of the runtime's piecewise-linear rule).
INTERP = "Linear point-slope"


@dataclass(frozen=True)
class Axis:
    """A breakpoint vector (a ``Simulink.Breakpoint`` object).

    Attributes
    ----------
    name : str
        Name of the MATLAB object.
    field : str
        ``FieldName`` (the name in generated code).
    source : tuple of str
        Path of the vector in the ``.mat`` (``("tables", "pump", "runner1", "zeta")``).
    unit : str
        SI unit in rptcal's spelling (``"rad/s"``, ``"N·m"``).
    description : str
        What it is.
    size : int
        Number of breakpoints.
    """

    name: str
    field: str
    source: tuple[str, ...]
    unit: str
    description: str
    size: int


@dataclass(frozen=True)
class Lookup:
    """A lookup table (a ``Simulink.LookupTable`` object with explicit breakpoint values).

    Attributes
    ----------
    name, field : str
        Object name and ``FieldName`` of the table data.
    source : tuple of str
        Path of the table data in the ``.mat``.
    axes : tuple of Axis
        Breakpoints 1, 2, … (rows first).
    unit, description : str
        Of the table data.
    extrap : {"Clip", "Linear"}
        The n-D Lookup Table block's ``ExtrapMethod`` (``InterpMethod`` is :data:`INTERP`).
    odd : bool
        Mirror the table for a negative last input (see the module docstring).
    inputs : tuple of str
        The runtime quantity on each axis (``("zeta", "lambda1")``).
    shape : tuple of int
        Shape of the table data.
    """

    name: str
    field: str
    source: tuple[str, ...]
    axes: tuple[Axis, ...]
    unit: str
    description: str
    extrap: str
    odd: bool
    inputs: tuple[str, ...]
    shape: tuple[int, ...]


@dataclass(frozen=True)
class Parameter:
    """A parameter of the struct ``rptcal_params`` (fields ``Value``, ``Unit``, ``Description``).

    Attributes
    ----------
    path : tuple of str
        Its place in the struct (``("runner1", "J_a")``).
    source : tuple of str
        Path of the value in the ``.mat``.
    unit, description : str
        SI unit (``""`` for text) and what it is.
    text : bool
        The value is text.
    shape : tuple of int
        Its shape in MATLAB (``(1, 1)`` for a number).
    """

    path: tuple[str, ...]
    source: tuple[str, ...]
    unit: str
    description: str
    text: bool
    shape: tuple[int, ...]


def usable_limits(zeta, lambda_min, lambda_max) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runtime's usable λ range as two 1-D tables over ζ, exact with Linear + Clip.

    The runtime (:func:`rptcal.runtime.rpt.usable_range`) takes on a ζ line that line's range
    ``[lambda_min[j], lambda_max[j]]``, strictly between two lines the intersection of both
    ranges (or, where they do not overlap, the linear blend of the two lines' limits), and
    clamps ζ to the table first. A 1-D table with linear interpolation and clipping gives exactly
    that when, on each interval whose lines overlap, two breakpoints one double-precision step
    inside the interval's ends carry the intersection: between them the table is constant, and
    no double lies between a line and its neighbouring breakpoint.

    Parameters
    ----------
    zeta : array_like
        The ζ lines, strictly increasing [-].
    lambda_min, lambda_max : array_like
        The stability limits of each line [-].

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        Breakpoints (strictly increasing) and the ``lambda_min``, ``lambda_max`` tables [-].
    """
    z = np.asarray(zeta, dtype=float).ravel()
    lo = np.asarray(lambda_min, dtype=float).ravel()
    hi = np.asarray(lambda_max, dtype=float).ravel()
    bp, tlo, thi = [z[0]], [lo[0]], [hi[0]]
    for j in range(z.size - 1):
        a, b = max(lo[j], lo[j + 1]), min(hi[j], hi[j + 1])
        if a <= b:
            p = float(np.nextafter(z[j], np.inf))
            q = float(np.nextafter(z[j + 1], -np.inf))
            inner = [p, q] if p < q else [p] if p == q else []
            bp += inner
            tlo += [a] * len(inner)
            thi += [b] * len(inner)
        bp.append(z[j + 1])
        tlo.append(lo[j + 1])
        thi.append(hi[j + 1])
    return np.array(bp), np.array(tlo), np.array(thi)


def simulink_unit(unit: str) -> str:
    """rptcal's spelling of a unit in Simulink's (ASCII) syntax: ``N·m`` → ``N*m``,
    ``kg·m²`` → ``kg*m^2``; ``""`` stays ``""`` (text)."""
    return (unit.replace("·", "*").replace("²", "^2").replace("³", "^3").replace("µ", "u")
            .replace(" ", "*"))


def mat_shape(value: Any) -> tuple[int, ...]:
    """The size of a value in MATLAB after :func:`scipy.io.savemat` (vectors as rows)."""
    a = np.asarray(value)
    if a.ndim == 0:
        return (1, 1)
    if a.ndim == 1:
        return (1, a.size)
    return tuple(int(n) for n in a.shape)


def _get(variables: Mapping[str, Any], path: tuple[str, ...]) -> Any:
    node: Any = variables
    for part in path:
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _numeric(value: Any) -> bool:
    return isinstance(value, np.ndarray | float | int | np.floating | np.integer | np.bool_) \
        and np.asarray(value).dtype.kind in "biuf"


class _Builder:
    def __init__(self, variables: Mapping[str, Any]) -> None:
        self.v = variables
        self.lookups: list[Lookup] = []

    def axis(self, name: str, field: str, source: tuple[str, ...], unit: str,
             description: str) -> Axis | None:
        value = _get(self.v, source)
        if not _numeric(value) or np.asarray(value).ndim != 1 or np.asarray(value).size < 2:
            return None
        return Axis(name, field, source, unit, description, int(np.asarray(value).size))

    def table(self, name: str, field: str, source: tuple[str, ...], axes: list[Axis | None],
              unit: str, description: str, extrap: str, inputs: tuple[str, ...],
              odd: bool = False) -> None:
        value = _get(self.v, source)
        if not _numeric(value) or any(a is None for a in axes):
            return
        shape = tuple(a.size for a in axes if a is not None)
        arr = np.asarray(value)
        if arr.shape != shape or not np.isfinite(arr).all():
            return
        self.lookups.append(Lookup(name, field, source, tuple(a for a in axes if a is not None),
                                   unit, description, extrap, odd, inputs, shape))


def _runner_tables(b: _Builder, mode: str, runner: str) -> None:
    i = runner.removeprefix("runner")
    base = ("tables", mode, runner)
    tag = f"{mode}_{runner}"
    where = f"{runner} in {mode} mode"
    zeta = b.axis(f"zeta_{tag}", "zeta", (*base, "zeta"), "1",
                  "speed ratio zeta = omega2/omega1 (the zeta lines)")
    lam = b.axis(f"lambda_{tag}", "lambda", (*base, "lambda"), "1",
                 f"tip speed ratio lambda{i} = R*omega{i}*A/Q of runner {i} (eq. 2)")
    clamp = (f"rptcal's runtime clamps zeta to the table and lambda{i} to "
             f"[lambda_min_{tag}, lambda_max_{tag}](zeta) before this lookup, so Clip never acts "
             "there; outside the limits the clamped value is held and the point counts as "
             "outside (SPEC 6)")
    for q, text in (("Ch", "head coefficient C_h = g*h/(0.5*(Q/A)^2) (eq. 1)"),
                    ("eta", "hydraulic efficiency eta (eq. 3)")):
        b.table(f"{q}_{tag}", q, (*base, f"{q}_filled"), [zeta, lam], "1",
                f"{text} of {where} over zeta (rows) and lambda{i} (columns), NaN-free: outside "
                f"each zeta line's measured range the line's end segments continue linearly; "
                f"{clamp}", "Clip", ("zeta", f"lambda{i}"))
    zl = b.axis(f"zeta_limits_{tag}", "zeta", (*base, "usable_zeta"), "1",
                "speed ratio zeta = omega2/omega1: the zeta lines and, inside each interval "
                "whose lines overlap, one double-precision step from each line")
    for q in ("lambda_min", "lambda_max"):
        b.table(f"{q}_{tag}", q, (*base, f"usable_{q}"), [zl], "1",
                f"stability limit {q} of {where} as the runtime uses it: on a zeta line its "
                "measured range, between two lines the intersection of both ranges; zeta "
                "outside the table takes the end line's range (Clip)", "Clip", ("zeta",))
    fq = (*base, "four_quadrant")
    if _get(b.v, fq) is None:
        return
    psi = b.axis(f"psi_{tag}", "psi", (*fq, "psi"), "rad",
                 "speed-ratio angle psi = atan2(omega2, omega1)")
    x = b.axis(f"x_{tag}", "x", (*fq, "x"), "rad",
               "flow angle x = atan2(Q/A, R*sqrt(omega1^2 + omega2^2))")
    n2 = "N^2 = (Q/A)^2 + R^2*(omega1^2 + omega2^2)"
    for q, text in (("WH", f"h{i} = N^2*WH/(2*g)"), ("WB", f"tau_h{i} = rho*A*R*N^2*WB")):
        b.table(f"{q}_{tag}", q, (*fq, q), [psi, x], "1",
                f"four-quadrant characteristic {q} of {where} (the {mode} mode's frame) over psi "
                f"(rows) and x (columns): {text}, {n2}; the runtime uses it outside the "
                "stability limits", "Clip", ("psi", "x"))


_FRICTION_TEXT = {"": "friction of the whole emulator drivetrain (IM + AF-PMSM)",
                  "im": "friction of the induction machine",
                  "pmsm": "friction of the AF-PMSM",
                  "fb": "eq. (9)'s friction term tau_fb (as eq9_friction says)"}


def _friction(b: _Builder, runner: str) -> None:
    i = runner.removeprefix("runner")
    base = ("friction", "emulator", runner)
    for key, (w, t) in FRICTION_TABLES.items():
        tag = {"": "f", "fb": "fb"}.get(key, f"f_{key}")
        omega = b.axis(f"omega_{tag}_{runner}", "omega", (*base, w), "rad/s",
                       f"speed omega{i} of drivetrain {i}")
        values = _get(b.v, (*base, w))
        odd = omega is not None and float(np.asarray(values).ravel()[0]) >= 0.0
        b.table(f"tau_{tag}_{runner}", "tau", (*base, t), [omega], "N·m",
                f"{_FRICTION_TEXT[key]} of drivetrain {i}, positive when braking, over "
                f"omega{i}; linear inter- and extrapolation"
                + ("; measured at omega >= 0 only: for omega < 0 use -table(-omega), 0 at "
                   "omega = 0" if odd else ""), "Linear", (f"omega{i}",), odd=odd)


def _dtc(b: _Builder, runner: str) -> None:
    i = runner.removeprefix("runner")
    base = ("dtc", runner)
    tau = b.axis(f"dtc_tau_target_{runner}", "tau_target", (*base, "tau_target"), "N·m",
                 f"wanted drive torque tau_r{i} (eq. 9)")
    omega = b.axis(f"dtc_omega_{runner}", "omega", (*base, "omega"), "rad/s",
                   f"speed omega{i}")
    w = _get(b.v, (*base, "omega"))
    odd = omega is not None and float(np.min(w)) >= 0.0
    b.table(f"dtc_{runner}", "tau_setpoint", (*base, "tau_setpoint"), [tau, omega], "N·m",
            f"DTC calibration of drive {i}: the setpoint to send for the wanted torque tau_r{i} "
            f"(rows) at omega{i} (columns); linear inter- and extrapolation"
            + ("; measured at omega >= 0 only: for omega < 0 use -table(-tau_r, -omega)"
               if odd else ""), "Linear", (f"tau_r{i}", f"omega{i}"), odd=odd)


# (parameter name, source relative to the runner's groups, unit, description)
_RIG_PARAMS = (
    ("runner_radius", ("rig", "machine", "runner_radius"), "m", "runner tip radius R"),
    ("runner_area", ("rig", "machine", "runner_area"), "m²", "flow area A of the runners"),
    ("rho", ("rig", "machine", "rho"), "kg/m³", "water density"),
    ("g", ("rig", "machine", "g"), "m/s²", "gravity"),
    ("nu", ("rig", "machine", "nu"), "m²/s", "kinematic viscosity of water"),
    ("torque_max", ("rig", "limits", "torque_max"), "N·m", "drive torque limit"),
    ("torque_rate_max", ("rig", "limits", "torque_rate_max"), "N·m/s",
     "drive torque rate limit"),
    ("omega_max", ("rig", "limits", "omega_max"), "rad/s", "overspeed limit"),
    ("roughness", ("rig", "conduit", "roughness"), "m", "conduit wall roughness"),
    ("friction_factor", ("rig", "conduit", "friction_factor"), "",
     "conduit friction factor model"),
    ("water_inertia", ("rig", "conduit", "water_inertia"), "1",
     "1: the water column's inertia is modelled, 0: algebraic flow"),
    ("segment_length", ("rig", "conduit", "segment_length"), "m", "conduit segment lengths"),
    ("segment_diameter", ("rig", "conduit", "segment_diameter"), "m",
     "conduit segment diameters"),
)
_RUNNER_PARAMS = (
    ("J_a", ("inertia", "hydraulic", "{r}", "J"), "kg·m²",
     "inertia of the hydraulic-setup drivetrain (J_a of eq. 9)"),
    ("J_b", ("inertia", "emulator", "{r}", "J"), "kg·m²",
     "inertia of the emulator drivetrain (J_b of eq. 9)"),
    ("alpha_a", ("friction", "hydraulic", "{r}", "alpha"), "N·m·s",
     "viscous friction coefficient of the hydraulic setup (tau_fa, eq. 10)"),
    ("beta_a", ("friction", "hydraulic", "{r}", "beta"), "N·m",
     "static friction of the hydraulic setup (tau_fa, eq. 10)"),
    ("alpha_b", ("friction", "emulator", "{r}", "alpha"), "N·m·s",
     "eq. (10) fit of the emulator drivetrain's friction (for information)"),
    ("beta_b", ("friction", "emulator", "{r}", "beta"), "N·m",
     "eq. (10) fit of the emulator drivetrain's friction (for information)"),
    ("eq9_friction", ("friction", "emulator", "{r}", "eq9_friction"), "",
     "what tau_fb counts: drivetrain (IM + AF-PMSM) or pmsm"),
    ("J_im", ("friction", "emulator", "{r}", "J_im"), "kg·m²",
     "inertia of the induction machine from its speed steps"),
    ("J_pmsm", ("friction", "emulator", "{r}", "J_pmsm"), "kg·m²",
     "inertia of the AF-PMSM from its speed steps"),
    ("dtc_reference", ("dtc", "{r}", "reference"), "",
     "torque the DTC map delivers: shaft (sensor) or airgap"),
    ("drive_lag", ("dtc", "{r}", "drive_lag"), "s", "identified torque lag of the drive"),
)


def _parameter(b: _Builder, path: tuple[str, ...], source: tuple[str, ...], unit: str,
               description: str) -> Parameter | None:
    value = _get(b.v, source)
    if isinstance(value, str):
        return Parameter(path, source, "", description, True, (1, len(value)))
    if not _numeric(value):
        return None
    return Parameter(path, source, unit, description, False, mat_shape(value))


def catalogue(variables: Mapping[str, Any]) -> tuple[list[Lookup], list[Parameter]]:
    """The lookup tables and parameters of an exported ``.mat`` (see the module docstring).

    Parameters
    ----------
    variables : mapping
        The ``.mat`` variables (:func:`rptcal.bundle.export.mat_variables`).

    Returns
    -------
    (list of Lookup, list of Parameter)
        In a fixed order: per mode and runner the C_h/η tables, limits and four-quadrant tables,
        then friction and DTC per runner; the rig parameters, then the runners'. Tables whose
        breakpoints have fewer than two values, or whose data are not finite, are left out.
    """
    b = _Builder(variables)
    tables = _get(variables, ("tables",)) or {}
    for mode in sorted(tables):
        for runner in sorted(tables[mode] if isinstance(tables[mode], Mapping) else ()):
            _runner_tables(b, mode, runner)
    found = {k for k in (_get(variables, ("dtc",)) or {}) if k.startswith("runner")}
    for top in ("friction", "inertia"):
        for sub in (_get(variables, (top,)) or {}).values():
            if isinstance(sub, Mapping):
                found |= {k for k in sub if k.startswith("runner")}
    runners = sorted(found)
    for runner in runners:
        _friction(b, runner)
    for runner in runners:
        _dtc(b, runner)
    params: list[Parameter] = []
    for name, source, unit, text in _RIG_PARAMS:
        p = _parameter(b, (name,), source, unit, text)
        if p is not None:
            params.append(p)
    for k in sorted(_get(variables, ("rig", "conduit", "minor_losses")) or {}):
        p = _parameter(b, ("minor_losses", k), ("rig", "conduit", "minor_losses", k), "1",
                       f"minor loss coefficient k of {k}")
        if p is not None:
            params.append(p)
    for runner in runners:
        for name, source, unit, text in _RUNNER_PARAMS:
            src = tuple(runner if s == "{r}" else s for s in source)
            p = _parameter(b, (runner, name), src, unit, text)
            if p is not None:
                params.append(p)
    return b.lookups, params
