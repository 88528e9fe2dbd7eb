"""Units of the numeric keys of the commands' ``--json`` summaries and of bundle items.

Every value inside rptcal is SI (SPEC §1); this module names the unit of a key, so that a summary
can carry a ``units`` mapping (:func:`summary_units`) and ``bundle inspect`` can print units.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

__all__ = ["unit_of", "summary_units", "STATISTICS"]

#: Keys that are a statistic of the quantity they are nested under (their unit is its unit).
STATISTICS = frozenset({"rms", "max", "min", "mean", "std", "median", "value", "old", "new"})

_EXACT: dict[str, str] = {
    "alpha": "N·m·s", "beta": "N·m", "fit_offset": "N·m", "rmse": "N·m",
    "raw_rmse": "N·m", "calibrated_rmse": "N·m", "fit_rmse_Ch": "1", "fit_rmse_eta": "1",
    "lambda_range": "1", "zeta_values": "1", "omega_range": "rad/s", "tau_range": "N·m",
    "tau_target": "N·m", "tau_setpoint": "N·m", "tau_set_meas": "N·m", "error": "N·m",
    "T0": "s", "T": "s", "t": "s", "t_range": "s", "t_start": "s", "t_end": "s",
    "from": "rad/s", "to": "rad/s", "frequency": "Hz", "damping": "N·m·s/rad",
    "damping_ref_model": "N·m·s/rad", "us_per_step": "µs", "seconds_per_step": "s",
    "wall_time": "s", "realtime_factor": "1", "drive_lag": "s", "settling_time": "s",
    "settling_time_ref_model": "s", "overshoot": "%", "overshoot_ref_model": "%",
    "overshoot_gap": "percentage points", "worst_overshoot_gap": "percentage points",
    "worst_added_ripple": "rad/s", "rel_error": "1", "rel_change": "1", "excitation": "N·m",
    "runner_radius": "m", "runner_area": "m²", "rho": "kg/m³", "g": "m/s²", "nu": "m²/s",
    "length": "m", "diameter": "m", "roughness": "m", "segment_length": "m",
    "segment_diameter": "m", "torque_max": "N·m", "torque_rate_max": "N·m/s",
    "omega_max": "rad/s", "omega_end": "rad/s", "fallhead": "m", "version": "1",
    "runner": "1", "bytes": "B", "max_abs_change": "as the item",
}

_PREFIX: tuple[tuple[str, str], ...] = (
    ("omega", "rad/s"), ("domega", "rad/s²"), ("tau", "N·m"), ("J", "kg·m²"), ("Q", "m³/s"),
    ("lambda", "1"), ("zeta", "1"), ("Ch", "1"), ("eta", "1"), ("alpha", "N·m·s"),
    ("beta", "N·m"), ("h1", "m"), ("h2", "m"), ("n_", "1"), ("plateau_omega", "rad/s"),
    ("plateau_tau", "N·m"), ("plateau_std", "N·m"), ("plateau_duration", "s"),
    ("trace_t", "s"), ("model_t", "s"), ("trace_omega", "rad/s"), ("model_omega", "rad/s"),
    ("lut_omega", "rad/s"), ("lut_tau", "N·m"), ("rmse", "N·m"), ("loss", "1"),
)

_SUFFIXES = re.compile(r"(_ref_model|_std|_im|_pmsm|_fb|_meas|_tests|_fit|_settled|_seen|_a)+$")


def unit_of(key: str) -> str | None:
    """The unit of a key (``"rad/s"``, ``"1"`` for dimensionless), or None when unknown.

    Parameters
    ----------
    key : str
        A summary key or bundle attribute/dataset name (``omega1``, ``J_std``, ``tau_h1_ref_model``).

    Returns
    -------
    str or None
    """
    if key in _EXACT:
        return _EXACT[key]
    if re.search(r"(^|_)n_", key) or key.endswith("_n"):
        return "1"     # counts: n_tests, J_im_n_steps
    base = _SUFFIXES.sub("", key)
    if base in _EXACT:
        return _EXACT[base]
    for prefix, unit in sorted(_PREFIX, key=lambda p: -len(p[0])):
        if key.startswith(prefix) or base.startswith(prefix):
            return unit
    return None


def _numeric(v: Any) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    if hasattr(v, "dtype") and getattr(v.dtype, "kind", "") in "iuf":
        return True
    if isinstance(v, (list, tuple)) and v:
        return all(_numeric(x) or x is None or (isinstance(x, float) and math.isnan(x))
                   for x in v)
    return False


def summary_units(summary: Any) -> dict[str, str]:
    """The units of every numeric key of a (nested) summary.

    A key is named by itself (``"alpha"``), a statistic by its quantity and itself
    (``"omega1.rms"``). Groupings such as ``runner1`` or ``pump`` are not part of the names, so
    one entry covers every runner and mode. Keys of unknown unit are left out.

    Parameters
    ----------
    summary : mapping
        The summary.

    Returns
    -------
    dict
        ``{key: unit}``, sorted by key.
    """
    out: dict[str, str] = {}

    def walk(node: Any, parent: str | None) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                k = str(k)
                if k in ("units", "warnings"):
                    continue
                if _numeric(v):
                    if k in STATISTICS and parent is not None:
                        u = unit_of(parent)
                        name = f"{parent}.{k}"
                    else:
                        u, name = unit_of(k), k
                    if u is not None:
                        out[name] = u
                else:
                    walk(v, k if unit_of(k) is not None else parent)
        elif isinstance(node, (list, tuple)):
            for v in node:
                walk(v, parent)

    walk(summary, None)
    return dict(sorted(out.items()))
