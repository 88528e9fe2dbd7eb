"""Synthetic steady-state CFD result set of the reference CR RPT (paper §3.1, SPEC §3.2).

The paper characterises its RPT with 380 steady CFD runs on lines of constant speed ratio ζ
(0.70 ≤ ζ ≤ 1.15 in pump mode, 0.70 ≤ ζ ≤ 1.00 in turbine mode) spanning the stability limits of λ.
:func:`cfd_result_set` produces such a set from the meanline model
(:class:`rptcal.synth.meanline.MeanlineRPT`), in the dimensional columns of SPEC §3.2:
``run_id, mode, omega1, omega2, Q, h1, h2, tau1, tau2, converged``.

* Each ζ line has its λ1 runs from ``lambda1_min`` to ``lambda1_max`` of the model's stability
  limits, both ends included; the interior runs are a uniform grid jittered by up to ±35 % of its
  spacing.
* Every run has its own speed, ω1 drawn uniformly in [90, 157] rad/s (capped so that neither runner
  exceeds 157 rad/s, 1500 rpm), ω2 = ζ·ω1, and Q from λ1 (eq. 2).
* Converged runs lie exactly on the model: λ, ζ, C_h (eq. 1) and η (eq. 3 / SPEC §3.2) derived from
  the columns equal the model's values to rounding.
* ``N_UNCONVERGED`` interior runs are marked ``converged = False`` and their heads and torques are
  perturbed by 4–12 %: a consumer must exclude them.

:func:`cfd_truth` gives the ground truth to be merged into ``truth.json``, and
:meth:`rptcal.synth.meanline.MeanlineRPT.from_truth` rebuilds the model from it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from rptcal import hydraulics
from rptcal.synth.meanline import MeanlineRPT

#: ζ lines of the set, per mode (paper §3.1, Fig. 4) [-]
ZETA_LINES: dict[str, tuple[float, ...]] = {
    "pump": tuple(round(0.70 + 0.05 * i, 2) for i in range(10)),
    "turbine": tuple(round(0.70 + 0.05 * i, 2) for i in range(7)),
}
#: runs per ζ line (10·24 + 7·20 = 380 runs, as in the paper)
RUNS_PER_LINE = {"pump": 24, "turbine": 20}
#: number of runs marked ``converged = False``
N_UNCONVERGED = 6
#: range of runner-1 speeds of the runs [rad/s]; no runner runs faster than the upper value
OMEGA1_RANGE = (90.0, 157.0)
#: relative jitter of the interior λ1 runs, as a fraction of the grid spacing [-]
LAMBDA_JITTER = 0.35
#: relative perturbation of heads and torques of an unconverged run [-]
UNCONVERGED_PERTURBATION = (0.04, 0.12)

COLUMNS = ["run_id", "mode", "omega1", "omega2", "Q", "h1", "h2", "tau1", "tau2", "converged"]


def _line_lambdas(rng: np.random.Generator, lam_min: float, lam_max: float, n: int) -> np.ndarray:
    grid = np.linspace(lam_min, lam_max, n)
    step = grid[1] - grid[0]
    jitter = rng.uniform(-LAMBDA_JITTER, LAMBDA_JITTER, n - 2) * step
    grid[1:-1] += jitter
    grid[0], grid[-1] = lam_min, lam_max   # the limits themselves are runs, exactly
    return grid


def cfd_result_set(rng: np.random.Generator, *, model: MeanlineRPT | None = None,
                   R: float = 0.138, A: float = 0.0598, rho: float = 998.0,
                   g: float = 9.81) -> pd.DataFrame:
    """A synthetic set of steady CFD runs of the meanline RPT on ζ lines (SPEC §3.2).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the jitter of λ1, the run speeds and the choice and perturbation of the
        unconverged runs; the same seed gives the same set.
    model : MeanlineRPT, optional
        The RPT; ``MeanlineRPT(R=R, A=A, rho=rho, g=g)`` with the tuned parameters when omitted.
    R, A, rho, g : float
        Runner tip radius [m] and area [m²] that make the runs dimensional, water density
        [kg/m³], gravitational acceleration [m/s²].

    Returns
    -------
    pandas.DataFrame
        One row per run, columns ``run_id`` (``"P-0.85-07"``: mode, ζ, 1-based run on the line),
        ``mode``, ``omega1``, ``omega2`` [rad/s], ``Q`` [m³/s], ``h1``, ``h2`` [m], ``tau1``,
        ``tau2`` (hydraulic torque magnitudes) [N·m], ``converged`` (bool).
    """
    if model is None:
        model = MeanlineRPT(R=R, A=A, rho=rho, g=g)
    else:  # the model's own machine constants, so the set is consistent with it
        R, A, rho, g = model.R, model.A, model.rho, model.g
    w_lo, w_hi = OMEGA1_RANGE
    parts = []
    for mode in ("pump", "turbine"):
        zetas = np.asarray(ZETA_LINES[mode])
        lam_min, lam_max = model.stability_limits(mode, zetas)
        n = RUNS_PER_LINE[mode]
        for zeta, lo, hi in zip(zetas, lam_min, lam_max, strict=True):
            lam1 = _line_lambdas(rng, float(lo), float(hi), n)
            omega1 = rng.uniform(w_lo, w_hi / max(1.0, float(zeta)), n)
            omega2 = zeta * omega1
            Q = hydraulics.flow_from_tip_speed_ratio(lam1, omega1, R, A)
            op = model.operating_point(mode, omega1, omega2, Q, R=R, A=A, rho=rho, g=g)
            ids = [f"{mode[0].upper()}-{zeta:.2f}-{k:02d}" for k in range(1, n + 1)]
            parts.append(pd.DataFrame({
                "run_id": ids, "mode": mode, "omega1": omega1, "omega2": omega2, "Q": Q,
                "h1": op["h1"], "h2": op["h2"], "tau1": op["tau1"], "tau2": op["tau2"],
                "converged": True, "_interior": np.r_[False, np.ones(n - 2, bool), False],
            }))
    frame = pd.concat(parts, ignore_index=True)
    # unconverged runs: interior runs only, so that every line keeps its full λ range
    candidates = np.flatnonzero(frame["_interior"].to_numpy())
    bad = np.sort(rng.choice(candidates, size=N_UNCONVERGED, replace=False))
    lo_p, hi_p = UNCONVERGED_PERTURBATION
    for col in ("h1", "h2", "tau1", "tau2"):
        factor = 1.0 + rng.choice([-1.0, 1.0], N_UNCONVERGED) * rng.uniform(lo_p, hi_p,
                                                                            N_UNCONVERGED)
        values = frame[col].to_numpy(copy=True)
        values[bad] *= factor
        frame[col] = values
    converged = frame["converged"].to_numpy(copy=True)
    converged[bad] = False
    frame["converged"] = converged
    frame = frame.drop(columns="_interior")
    frame["run_id"] = frame["run_id"].astype(str)
    frame["mode"] = frame["mode"].astype(str)
    return frame[COLUMNS]


def cfd_truth(model: MeanlineRPT | None = None, frame: pd.DataFrame | None = None) -> dict[str, Any]:
    """Ground truth of :func:`cfd_result_set`, JSON-serialisable, for ``truth.json``.

    Parameters
    ----------
    model : MeanlineRPT, optional
        The model the set was made from (the tuned default when omitted).
    frame : pandas.DataFrame, optional
        The set itself; when given, the ids of its unconverged runs are listed too.

    Returns
    -------
    dict
        ``meanline_params`` (every :class:`MeanlineParams` field), ``machine`` (R [m], A [m²],
        rho [kg/m³], g [m/s²]), ``stability_limits`` (the criteria parameters and, per mode, the
        limits ``lambda1_min``, ``lambda1_max`` on each ζ line), ``nominal`` (per mode, see
        :meth:`MeanlineRPT.nominal`), ``zeta_lines``, ``runs_per_line``, ``n_runs``,
        ``n_unconverged`` and, with ``frame``, ``unconverged_run_ids``. The whole dict, or a
        document holding it under ``"cfd"``, rebuilds the model with
        :meth:`MeanlineRPT.from_truth`.
    """
    if model is None:
        model = MeanlineRPT()
    out = model.to_dict()
    p = out["meanline_params"]
    limits: dict[str, Any] = {
        "criteria": {k: p[k] for k in ("pump_stall_incidence", "pump_eta_min",
                                       "turbine_eta_min", "turbine_incidence",
                                       "limit_smoothing")},
        "description": {
            "pump": "lambda1_max: soft-min of the runners' stall incidence and of the zero slope "
                    "of h1+h2 vs Q; lambda1_min: soft-max of eta_i = pump_eta_min",
            "turbine": "lambda1_max: soft-min of eta_i = turbine_eta_min and of the zero slope of "
                       "h1+h2 vs Q; lambda1_min: soft-max of the runners' separation incidence",
        },
    }
    for mode in ("pump", "turbine"):
        lo, hi = model.stability_limits(mode, np.asarray(ZETA_LINES[mode]))
        limits[mode] = {"zeta": list(ZETA_LINES[mode]), "lambda1_min": lo.tolist(),
                        "lambda1_max": hi.tolist()}
    out["stability_limits"] = limits
    out["nominal"] = {mode: model.nominal(mode) for mode in ("pump", "turbine")}
    out["zeta_lines"] = {mode: list(z) for mode, z in ZETA_LINES.items()}
    out["runs_per_line"] = dict(RUNS_PER_LINE)
    out["n_runs"] = int(sum(len(ZETA_LINES[m]) * RUNS_PER_LINE[m] for m in ZETA_LINES))
    out["n_unconverged"] = N_UNCONVERGED
    if frame is not None:
        out["unconverged_run_ids"] = frame.loc[~frame["converged"], "run_id"].tolist()
    return out
