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

With ``four_quadrant=True`` (what ``rptcal synth`` writes) the set also holds steady runs of the
four-quadrant surrogate (:mod:`rptcal.synth.four_quadrant`) outside both modes' stability regions,
made by :func:`four_quadrant_runs` from their own random stream, and a column ``region``
(``"stable"`` for the line runs, ``"four_quadrant"`` for the others); the line runs stay
byte-identical to the set without them. Column semantics of those runs, in the frame of their
``mode`` (SPEC §1, §7.1):

* ``omega1, omega2, Q`` signed: > 0 in the mode's directions of rotation and flow;
* ``h1, h2`` signed head, rise (pump) or drop (turbine) in the mode's flow direction;
* ``tau1, tau2`` the hydraulic torque counted in the direction of the mode's normal torque:
  ``τ_h`` in turbine mode, ``−τ_h`` in pump mode (τ_h signed as SPEC §1), so that runs in normal
  operation read as today's positive magnitudes;
* ``converged`` True.

The directions (x, ψ) of :mod:`rptcal.four_quadrant` lie on a jittered grid over the sphere
(:data:`FQ_STEP` in x, ψ spaced by about FQ_STEP/cos x), with exact zero-flow runs (x = 0) and
standstill runs (ω1 = ω2 = 0); directions inside either mode's stability region are left to the
line runs, and one zone, :data:`FQ_EXCLUDED_ZONE` (forward flow with both runners reversed, in
the pump frame), is left out on purpose so that a table builder must extend there. Around the
frictionless runaway of the turbine frame (both torques zero,
:func:`rptcal.synth.four_quadrant.runaway_direction`) a denser cluster of runs resolves the
runaway speed.

:func:`cfd_truth` gives the ground truth to be merged into ``truth.json``, and
:meth:`rptcal.synth.meanline.MeanlineRPT.from_truth` rebuilds the model from it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from rptcal import four_quadrant as fq
from rptcal import hydraulics
from rptcal.synth import four_quadrant as synth4q
from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT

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
#: the optional column that tells line runs (``"stable"``) from four-quadrant runs
REGION_COLUMN = "region"
REGIONS = ("stable", "four_quadrant")

#: grid step of the four-quadrant runs in the flow angle x (and in ψ at x = 0) [deg]
FQ_STEP = 7.5
#: jitter of the four-quadrant runs, as a fraction of the grid step [-]
FQ_JITTER = 0.35
#: fewest ψ directions on a row of constant x (the rows next to the poles) [-]
FQ_MIN_PER_ROW = 6
#: speed cap of the four-quadrant runs: no runner faster [rad/s]
FQ_SPEED_MAX = 157.0
#: flow cap of the four-quadrant runs: |Q| at most [m³/s]
FQ_FLOW_MAX = 0.6
#: a run's velocity scale N is drawn in this fraction of the largest one the caps allow [-]
FQ_SCALE_RANGE = (0.55, 1.0)
#: the zone left out on purpose: (frame, key of rptcal.four_quadrant.ZONES)
FQ_EXCLUDED_ZONE = ("pump", "reverse_rotation")
#: offsets of the runaway cluster from the frictionless runaway direction, in x and ψ [deg]
FQ_RUNAWAY_OFFSETS = ((-3.0, -1.5, 0.0, 1.5, 3.0), (-6.0, -3.0, 0.0, 3.0, 6.0))
#: spawn key appended to the set's seed sequence for the four-quadrant stream (ASCII "4Q")
FQ_SPAWN_KEY = 0x3451


def _line_lambdas(rng: np.random.Generator, lam_min: float, lam_max: float, n: int) -> np.ndarray:
    grid = np.linspace(lam_min, lam_max, n)
    step = grid[1] - grid[0]
    jitter = rng.uniform(-LAMBDA_JITTER, LAMBDA_JITTER, n - 2) * step
    grid[1:-1] += jitter
    grid[0], grid[-1] = lam_min, lam_max   # the limits themselves are runs, exactly
    return grid


def four_quadrant_stream(rng: np.random.Generator) -> np.random.Generator:
    """The random stream of the four-quadrant runs, derived from ``rng`` without drawing from it.

    A child of ``rng``'s seed sequence with the fixed spawn key :data:`FQ_SPAWN_KEY` (stateless:
    the same seed always gives the same stream, and ``rng`` is left as it was, so the line runs
    are the same with or without the four-quadrant runs).
    """
    ss = rng.bit_generator.seed_seq
    if not isinstance(ss, np.random.SeedSequence):
        raise TypeError("four-quadrant runs: rng must be seeded from a numpy SeedSequence")
    child = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, FQ_SPAWN_KEY),
                                   pool_size=ss.pool_size)
    return np.random.default_rng(child)


def _sphere_directions(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Jittered grid of pump-frame directions (x, ψ) [rad] over the whole sphere.

    Rows of x every FQ_STEP from −90° to 90° (x jittered, except the zero-flow row x = 0 and the
    poles), on each row ψ evenly spaced by about FQ_STEP/cos x with a random phase and jitter;
    one standstill direction (ψ = 0) per pole.
    """
    step = FQ_STEP
    n_half = int(round(90.0 / step))
    xs, psis = [np.array([-90.0, 90.0])], [np.zeros(2)]
    for k in range(-n_half + 1, n_half):
        x0 = k * step
        n = max(FQ_MIN_PER_ROW, int(round(360.0 / step * np.cos(np.radians(x0)))))
        dpsi = 360.0 / n
        psi = -180.0 + dpsi * (np.arange(n) + rng.uniform(0.0, 1.0)
                               + rng.uniform(-FQ_JITTER, FQ_JITTER, n))
        psi = (psi + 180.0) % 360.0 - 180.0
        x = np.full(n, x0) if k == 0 else x0 + rng.uniform(-FQ_JITTER, FQ_JITTER, n) * step
        xs.append(x)
        psis.append(psi)
    return np.radians(np.concatenate(xs)), np.radians(np.concatenate(psis))


def _runaway_cluster(model: MeanlineRPT, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Pump-frame directions [rad] of a small jittered grid around the turbine frame's runaway."""
    xr, pr = synth4q.runaway_direction(model)
    dx, dp = (np.asarray(o) for o in FQ_RUNAWAY_OFFSETS)
    gx, gp = np.meshgrid(dx, dp, indexing="ij")
    jx = rng.uniform(-0.2, 0.2, gx.size) * np.min(np.diff(dx))
    jp = rng.uniform(-0.2, 0.2, gp.size) * np.min(np.diff(dp))
    x_t = xr + np.radians(gx.ravel() + jx)
    p_t = pr + np.radians(gp.ravel() + jp)
    x_p, p_p, _, _ = fq.mirror_mode(x_t, p_t, 0.0, 0.0)     # into the pump frame
    return x_p, p_p


def _keep(model: MeanlineRPT, x: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Pump-frame directions outside both stability regions and outside the excluded zone."""
    xt, pt, _, _ = fq.mirror_mode(x, psi, 0.0, 0.0)
    frame, zone = FQ_EXCLUDED_ZONE
    zx, zp = (x, psi) if frame == "pump" else (xt, pt)
    return (~synth4q.in_stability_region(model, "pump", x, psi)
            & ~synth4q.in_stability_region(model, "turbine", xt, pt)
            & (fq.zone_of(zx, zp) != zone))


def four_quadrant_runs(rng: np.random.Generator, model: MeanlineRPT) -> pd.DataFrame:
    """Steady "CFD" runs of the four-quadrant surrogate outside the stability regions.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the jitter, the run sizes and the mode of each run (use
        :func:`four_quadrant_stream`).
    model : MeanlineRPT
        The RPT and its machine constants.

    Returns
    -------
    pandas.DataFrame
        :data:`COLUMNS` plus ``region`` = ``"four_quadrant"``; ``run_id`` ``"P4Q-017"`` (pump
        frame) or ``"T4Q-017"`` (turbine frame), numbered over all the runs; half of the runs in
        each mode's frame; column semantics in the module notes.
    """
    R, A = model.R, model.A
    x, psi = _sphere_directions(rng)
    keep = _keep(model, x, psi)
    x, psi = x[keep], psi[keep]
    xc, pc = _runaway_cluster(model, rng)
    keep = _keep(model, xc, pc)
    x, psi = np.concatenate([x, xc[keep]]), np.concatenate([psi, pc[keep]])
    n = x.size
    # velocity scale N [m/s]: the largest the speed and flow caps allow, times a random factor
    cx, sx = np.cos(x), np.sin(x)
    big = np.maximum(np.abs(np.cos(psi)), np.abs(np.sin(psi)))
    with np.errstate(divide="ignore"):
        n_speed = np.where(cx * big > 1e-12, R * FQ_SPEED_MAX / (cx * big), np.inf)
        n_flow = np.where(np.abs(sx) > 1e-12, FQ_FLOW_MAX / (A * np.abs(sx)), np.inf)
    scale = np.minimum(n_speed, n_flow) * rng.uniform(*FQ_SCALE_RANGE, n)
    pole = np.abs(np.abs(x) - 0.5 * np.pi) < 1e-12
    speed = np.where(pole, 0.0, scale * cx / R)
    omega1, omega2 = speed * np.cos(psi), speed * np.sin(psi)
    Q = np.where(x == 0.0, 0.0, A * scale * sx)
    # half of the runs in each mode's frame
    turbine = np.zeros(n, dtype=bool)
    turbine[rng.permutation(n)[: n // 2]] = True
    mode = np.where(turbine, "turbine", "pump")
    sign = np.where(turbine, -1.0, 1.0)
    omega1, omega2, Q = sign * omega1 + 0.0, sign * omega2 + 0.0, sign * Q + 0.0
    cols: dict[str, np.ndarray] = {k: np.empty(n) for k in ("h1", "h2", "tau1", "tau2")}
    for m, sel in (("pump", ~turbine), ("turbine", turbine)):
        r = synth4q.four_quadrant(model, m, omega1[sel], omega2[sel], Q[sel])
        s = -1.0 if m == "pump" else 1.0       # the mode's normal torque direction
        for i in ("1", "2"):
            cols["h" + i][sel] = r["h" + i]
            cols["tau" + i][sel] = s * r["tau_h" + i]
    ids = [f"{m[0].upper()}4Q-{k:03d}" for k, m in enumerate(mode, start=1)]
    frame = pd.DataFrame({"run_id": ids, "mode": mode.astype(str), "omega1": omega1,
                          "omega2": omega2, "Q": Q, **cols, "converged": True})
    frame[REGION_COLUMN] = "four_quadrant"
    return frame[[*COLUMNS, REGION_COLUMN]]


def cfd_result_set(rng: np.random.Generator, *, model: MeanlineRPT | None = None,
                   R: float = 0.138, A: float = 0.0598, rho: float = 998.0,
                   g: float = 9.81, four_quadrant: bool = False) -> pd.DataFrame:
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
    four_quadrant : bool
        Append the four-quadrant runs of :func:`four_quadrant_runs` (own stream,
        :func:`four_quadrant_stream`) and the column ``region``; ``rptcal synth`` sets it.
        Without it the set is the line runs alone, in the columns :data:`COLUMNS`.

    Returns
    -------
    pandas.DataFrame
        One row per run, columns ``run_id`` (``"P-0.85-07"``: mode, ζ, 1-based run on the line),
        ``mode``, ``omega1``, ``omega2`` [rad/s], ``Q`` [m³/s], ``h1``, ``h2`` [m], ``tau1``,
        ``tau2`` (hydraulic torque magnitudes) [N·m], ``converged`` (bool); with
        ``four_quadrant`` also ``region`` and the four-quadrant runs after the line runs (signed
        columns, see the module notes).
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
    frame = frame[COLUMNS]
    if not four_quadrant:
        return frame
    frame = frame.assign(**{REGION_COLUMN: "stable"})
    runs = four_quadrant_runs(four_quadrant_stream(rng), model)
    return pd.concat([frame, runs], ignore_index=True)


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
    out["four_quadrant"] = four_quadrant_truth(model, frame)
    return out


def four_quadrant_truth(model: MeanlineRPT, frame: pd.DataFrame | None = None) -> dict[str, Any]:
    """The ``four_quadrant`` entry of :func:`cfd_truth`: the surrogate, its runs, its runaway.

    Returns
    -------
    dict
        ``model`` (what the surrogate is), ``blend_half_width_deg`` and ``blend``, the smallest
        flow angle of each mode's stability region ``stability_region_min_x_deg`` (all outside
        the blend band), ``excluded_zone`` (``frame``, ``zone``, ``description``), ``grid`` (the
        run layout), ``columns`` (the signed column semantics), ``runaway_direction`` (turbine
        frame, no friction: ``x_deg``, ``psi_deg``, ``zeta``, ``lambda1``, ``lambda2``) and, from
        ``frame``, ``n_runs`` and ``n_runs_by_mode`` (0 without four-quadrant runs).
    """
    frame_name, zone = FQ_EXCLUDED_ZONE
    xr, pr = synth4q.runaway_direction(model)
    lam = 1.0 / (math.tan(xr) * math.hypot(1.0, math.tan(pr)))
    min_x = {}
    for mode in ("pump", "turbine"):
        z = np.linspace(*ZETA_RANGE[mode], 201)
        _, hi = model.stability_limits(mode, z)
        min_x[mode] = float(np.degrees(np.min(np.arctan(1.0 / (hi * np.sqrt(1.0 + z * z))))))
    runs = (frame[frame[REGION_COLUMN] == "four_quadrant"]
            if frame is not None and REGION_COLUMN in frame.columns else None)
    by_mode = ({m: int((runs["mode"] == m).sum()) for m in ("pump", "turbine")}
               if runs is not None else {"pump": 0, "turbine": 0})
    return {
        "model": "rptcal.synth.four_quadrant: the meanline velocity triangles in homogeneous "
                 "pump-frame velocities (Q/A, r_m*omega1, r_m*omega2); pump branch (slip) for "
                 "forward flow, turbine branch (turning) for reverse flow; "
                 "h_i = (u_i*dcu_i -+ L_i/2)/g, tau_h,i = -rho*Q*r_m*dcu_i (pump frame)",
        "blend_half_width_deg": synth4q.BLEND_HALF_WIDTH_DEG,
        "blend": "C1 smoothstep of the pump-frame flow angle x = atan2(Q/A, R*|omega|): weight "
                 "of the pump branch 1 for x >= +6 deg, 0 for x <= -6 deg, 1/2 at Q = 0",
        "stability_region_min_x_deg": min_x,
        "excluded_zone": {"frame": frame_name, "zone": zone, "description": fq.ZONES[zone]},
        "grid": {"step_deg": FQ_STEP, "jitter": FQ_JITTER, "speed_max": FQ_SPEED_MAX,
                 "flow_max": FQ_FLOW_MAX, "runaway_offsets_deg": [list(o) for o in
                                                                 FQ_RUNAWAY_OFFSETS]},
        "columns": "region 'four_quadrant'; omega1, omega2, Q, h1, h2 signed in the frame of the "
                   "run's mode; tau1, tau2 = tau_h (turbine) or -tau_h (pump), tau_h signed as "
                   "SPEC 1",
        "runaway_direction": {"frame": "turbine", "x_deg": math.degrees(xr),
                              "psi_deg": math.degrees(pr), "zeta": math.tan(pr),
                              "lambda1": lam, "lambda2": lam * math.tan(pr)},
        "n_runs": int(sum(by_mode.values())),
        "n_runs_by_mode": by_mode,
    }
