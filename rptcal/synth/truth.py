"""The ground truth of the synthetic datasets: the rig-level parts of ``truth.json``, ``plant.toml``.

:func:`ground_truth` gives the true friction, inertia and DTC drive of ``truth.json``;
:func:`plant_text` the true emulator rig as a plant file for ``rptcal emulate --plant``;
:func:`plain` makes any of it JSON-ready.

Four-quadrant steady states of the true RPT (:mod:`rptcal.synth.four_quadrant`) in its conduit,
the ground truth of the transients beyond the stability region (issue 16):
:func:`steady_flows` (every steady flow at fixed speeds), :func:`steady_flow_four_quadrant` (the
one the water column settles at) and :func:`runaway` (load rejection: both runners free against
their friction, eq. 10).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rptcal import hydraulics
from rptcal.errors import ComputationError, InputError
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.rig_model import LINEAR_FIT_RANGE, ReferenceRig

if TYPE_CHECKING:   # scipy and the meanline model are imported where used (plant files import
    # this package on the emulate start-up path)
    from rptcal.synth.meanline import MeanlineRPT

__all__ = ["plain", "ground_truth", "plant_text", "steady_flows", "steady_flow_four_quadrant",
           "runaway"]


def plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [plain(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    return obj



def ground_truth(rig: ReferenceRig, plan: ExperimentPlan) -> dict:
    """The rig-level parts of ``truth.json``: friction, inertia and DTC drive.

    Parameters
    ----------
    rig : ReferenceRig
        True physics.
    plan : ExperimentPlan
        The tests (the DTC grid of the ``dtc`` entry is the plan's map grid).

    Returns
    -------
    dict
        ``{"friction", "inertia", "dtc"}``.
    """
    friction: dict[str, dict] = {"hydraulic": {}, "emulator": {}}
    inertia: dict[str, dict] = {"hydraulic": {}, "emulator": {}}
    dtc: dict[str, Any] = {}
    omega = np.asarray(plan.dtc_speeds, dtype=float)
    tau_set = np.asarray(plan.dtc_setpoints, dtype=float)
    for i in (1, 2):
        r = f"runner{i}"
        hyd = rig.hydraulic_drivetrain(i)
        friction["hydraulic"][r] = {"alpha": hyd.friction.alpha, "beta": hyd.friction.beta}
        inertia["hydraulic"][r] = hyd.inertia
        emu = rig.emulator_drivetrain(i)
        alpha, beta = rig.emulator_linear_fit(i)
        friction["emulator"][r] = {"im": emu.friction_im.to_dict(),
                                   "pmsm": emu.friction_pmsm.to_dict(),
                                   "alpha": alpha, "beta": beta,
                                   "fit_range": list(LINEAR_FIT_RANGE)}
        inertia["emulator"][r] = emu.inertia
        sensor = rig.true_drive_torque(i, tau_set[:, None], omega[None, :])
        dtc[r] = {"lag": emu.drive.lag, "drive": emu.drive.to_dict(),
                  "grid": {"omega": omega, "tau_set": tau_set, "sensor_torque": sensor,
                           "error": sensor - tau_set[:, None]}}
    dtc["model"] = ("steady sensor torque tau = tau_set + e(tau_set, omega) - tau_f_im(omega); "
                    "air-gap torque = first-order lag 'lag' of tau_set + e; grid arrays are "
                    "(n_tau_set x n_omega)")
    friction["emulator"]["note"] = ("alpha, beta: best linear fit of im + pmsm over fit_range "
                                    "(for information); each machine: alpha*omega + "
                                    "beta*sign(omega) + gamma*omega*|omega|")
    return plain({"friction": friction, "inertia": inertia, "dtc": dtc})


def plant_text(rig: ReferenceRig, measured: dict, seed: int) -> str:
    """``plant.toml``: the true emulator rig for ``rptcal emulate --plant`` (its drivetrains, the
    drives' true torque response and lag, the encoder and the torque sensors of the DTC-map log)."""
    from rptcal.runtime.plant_file import plant_dict, plant_toml

    offsets = (measured.get("torque_offsets") or {}).get("emulator") or {}
    d = plant_dict(rig, encoder_ppr=int(measured.get("encoder_ppr", 1024)),
                   shaft_noise=float(measured.get("torque_noise_std", 0.0)),
                   offsets=(float(offsets.get("runner1", 0.0)),
                            float(offsets.get("runner2", 0.0))),
                   seed=seed, description=f"synthetic reference rig of rptcal synth, seed {seed}")
    return plant_toml(d)


# ---------------------------------------------------------------------------------------------
# four-quadrant steady states of the true RPT in its conduit
# ---------------------------------------------------------------------------------------------

def _check_mode(mode: str) -> str:
    from rptcal.synth.meanline import _check_mode as check

    return check(mode)


def _machine(rig: Any) -> tuple[float, float, float, float]:
    m = rig.machine
    return float(m.runner_radius), float(m.runner_area), float(m.rho), float(m.g)


def _balance(mode: str, omega1: float, omega2: float, fallhead: float, rig: Any,
             model: MeanlineRPT):
    """H_drive(Q) − h_loss(Q) of SPEC §2 at fixed speeds, in the mode's frame [m]."""
    from rptcal.synth import four_quadrant as synth4q

    R, A, rho, g = _machine(rig)
    sign = 1.0 if mode == "pump" else -1.0

    def F(Q):
        r = synth4q.four_quadrant(model, mode, omega1, omega2, Q, R=R, A=A, rho=rho, g=g)
        return (sign * (r["h1"] + r["h2"] - fallhead)
                - np.asarray(hydraulics.conduit_head_loss(Q, rig), dtype=float))

    return F


def steady_flows(mode: str, omega1: float, omega2: float, fallhead: float, rig: Any,
                 model: MeanlineRPT) -> list[tuple[float, bool]]:
    """Every steady flow of the RPT in its conduit at fixed speeds, any signs.

    The roots of ``F(Q) = H_drive(Q) − h_loss(Q)`` (SPEC §2: pump ``h1 + h2 − Δh``, turbine
    ``Δh − h1 − h2``; heads of the four-quadrant surrogate, ``h_loss`` the signed
    :func:`rptcal.hydraulics.conduit_head_loss`). F → +∞ for Q → −∞ and −∞ for Q → +∞ (the
    losses grow like Q²), so there is at least one root; found on a fine scan of a bracket wide
    enough for F to have its far-field sign at both ends, each refined with Brent's method.

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Frame of the speeds and the flows.
    omega1, omega2 : float
        Runner speeds, signed (0 allowed) [rad/s].
    fallhead : float
        Level difference Δh between the reservoirs [m].
    rig : rptcal.rig.Rig or duck-typed equivalent
        Machine constants and conduit.
    model : MeanlineRPT
        The RPT.

    Returns
    -------
    list of (float, bool)
        ``(Q, stable)`` in increasing Q [m³/s]; ``stable`` where dF/dQ < 0 (a rigid water
        column, ``(L/(gA))·dQ/dt = F(Q)``, returns to it).
    """
    _check_mode(mode)
    omega1, omega2, fallhead = float(omega1), float(omega2), float(fallhead)
    if not all(math.isfinite(v) for v in (omega1, omega2, fallhead)):
        raise InputError(f"steady flow: non-finite input omega1={omega1}, omega2={omega2}, "
                         f"fallhead={fallhead}")
    from scipy.optimize import brentq

    R, A, _, g = _machine(rig)
    F = _balance(mode, omega1, omega2, fallhead, rig, model)
    # a flow scale from the blade speed and the fallhead: the roots lie well inside a few of it
    q = A * (R * math.hypot(omega1, omega2) + math.sqrt(2.0 * g * abs(fallhead)) + 0.1)
    for _ in range(60):
        if F(-q) > 0.0 and F(q) < 0.0:
            break
        q *= 2.0
    else:
        raise ComputationError(f"steady flow, {mode} mode: no bracket at omega1={omega1:g}, "
                               f"omega2={omega2:g} rad/s, fallhead={fallhead:g} m")
    grid = np.linspace(-q, q, 4001)
    if not np.any(grid == 0.0):
        grid = np.sort(np.r_[grid, 0.0])
    f = F(grid)
    roots: list[tuple[float, bool]] = []
    for k in np.flatnonzero(f[:-1] * f[1:] <= 0.0):
        a, b = grid[k], grid[k + 1]
        if f[k] == 0.0:
            Q = float(a)
        elif f[k + 1] == 0.0:
            continue        # the next interval starts there
        else:
            Q = float(brentq(lambda v: float(F(v)), a, b, xtol=1e-14, rtol=1e-13))
        h = 1e-7 * q
        roots.append((Q, bool(F(Q + h) < F(Q - h))))
    return roots


def steady_flow_four_quadrant(mode: str, omega1: float, omega2: float, fallhead: float,
                              rig: Any, model: MeanlineRPT, *, Q0: float | None = None) -> float:
    """Signed steady flow of the RPT in its conduit at fixed speeds (any signs, standstill too).

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Frame of the speeds and the flow (SPEC §1, §7.1).
    omega1, omega2 : float
        Runner speeds, signed [rad/s].
    fallhead : float
        Level difference Δh between the reservoirs [m].
    rig : rptcal.rig.Rig or duck-typed equivalent
        Uses ``rig.machine`` (R, A, ρ, g) and the conduit (:func:`conduit_head_loss`).
    model : MeanlineRPT
        The RPT (the four-quadrant surrogate of :mod:`rptcal.synth.four_quadrant`).
    Q0 : float, optional
        The flow the water column starts from [m³/s]: the result is the steady flow it settles
        at (the first root of F in the direction of F(Q0)). Without it, the stable root of the
        largest Q (the mode's normal operation, where a normal operating point exists); inside
        the stability limits this is :func:`rptcal.synth.meanline.steady_flow`'s result.

    Returns
    -------
    float
        Q [m³/s], > 0 in the mode's flow direction.
    """
    roots = steady_flows(mode, omega1, omega2, fallhead, rig, model)
    if Q0 is None:
        stable = [Q for Q, ok in roots if ok]
        return stable[-1] if stable else roots[-1][0]
    Q0 = float(Q0)
    f0 = float(_balance(mode, float(omega1), float(omega2), float(fallhead), rig, model)(Q0))
    qs = [Q for Q, _ in roots]
    if f0 > 0.0:
        ahead = [Q for Q in qs if Q >= Q0]
        return ahead[0]
    if f0 < 0.0:
        behind = [Q for Q in qs if Q <= Q0]
        return behind[-1]
    return Q0


def runaway(mode: str = "turbine", *, fallhead: float, rig: Any, model: MeanlineRPT,
            friction: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0)),
            ) -> tuple[float, float, float]:
    """Runaway of both runners after a load rejection (no AF-PMSM torque): (ω1, ω2, Q).

    The steady state where each runner's hydraulic torque balances its friction (eq. 10),
    ``τ_h,i = α_i·ω_i + β_i·sign(ω_i)``, and the conduit is in balance,
    ``Δh − h1 − h2 − h_loss(Q) = 0`` (turbine frame). Without friction the direction is
    :func:`rptcal.synth.four_quadrant.runaway_direction` (both Euler torques zero) and its size
    follows from the conduit; that point starts a Newton-type solve (``scipy.optimize.root``).

    Parameters
    ----------
    mode : {"turbine", "pump"}
        Frame of the result. Turbine: the runaway of a load rejection (ω, Q > 0). Pump: the same
        state seen from the pump frame, where a pump trip ends (reverse flow, reverse rotation:
        ``−(ω1, ω2, Q)`` of the turbine frame).
    fallhead : float
        Level difference Δh, > 0 [m].
    rig : rptcal.rig.Rig or duck-typed equivalent
        Machine constants and conduit.
    model : MeanlineRPT
        The RPT.
    friction : ((α1, β1), (α2, β2))
        Friction of each drivetrain, eq. (10): α [N·m·s/rad], β [N·m], both ≥ 0.

    Returns
    -------
    (float, float, float)
        ω1, ω2 [rad/s], Q [m³/s] in the frame of ``mode``.

    Raises
    ------
    ComputationError
        If the solve does not converge.
    """
    from scipy.optimize import root

    from rptcal.synth import four_quadrant as synth4q

    _check_mode(mode)
    fallhead = float(fallhead)
    if not (math.isfinite(fallhead) and fallhead > 0.0):
        raise InputError(f"runaway: fallhead must be > 0, got {fallhead!r}")
    (a1, b1), (a2, b2) = ((float(a), float(b)) for a, b in friction)
    if min(a1, b1, a2, b2) < 0.0:
        raise InputError(f"runaway: friction coefficients must be >= 0, got {friction!r}")
    R, A, rho, g = _machine(rig)
    # frictionless start: the direction of zero torque, its size from the conduit balance
    xr, pr = synth4q.runaway_direction(model)
    unit = {"Q": A * math.sin(xr), "w1": math.cos(xr) * math.cos(pr) / R,
            "w2": math.cos(xr) * math.sin(pr) / R}
    r1 = synth4q.four_quadrant(model, "turbine", unit["w1"], unit["w2"], unit["Q"],
                               R=R, A=A, rho=rho, g=g)
    k_rpt = float(r1["h1"] + r1["h2"])                             # head per N² [m·s²/m²]
    k_cond = float(hydraulics.conduit_head_loss(unit["Q"], rig))   # the same, rough conduit
    n0 = math.sqrt(fallhead / max(k_rpt + k_cond, 1e-12))
    x0 = np.array([unit["w1"] * n0, unit["w2"] * n0, unit["Q"] * n0])
    scale = np.abs(x0)
    tau_scale = rho * A * R * (n0 * n0)

    def residual(z):
        w1, w2, Q = z * scale
        r = synth4q.four_quadrant(model, "turbine", w1, w2, Q, R=R, A=A, rho=rho, g=g)
        return [(float(r["tau_h1"]) - a1 * w1 - b1 * math.copysign(1.0, w1)) / tau_scale,
                (float(r["tau_h2"]) - a2 * w2 - b2 * math.copysign(1.0, w2)) / tau_scale,
                (fallhead - float(r["h1"] + r["h2"])
                 - float(hydraulics.conduit_head_loss(Q, rig))) / fallhead]

    sol = root(residual, np.ones(3), method="hybr", options={"xtol": 1e-13})
    if not sol.success or max(abs(v) for v in residual(sol.x)) > 1e-9:
        raise ComputationError(f"runaway at fallhead {fallhead:g} m: the solve did not converge "
                               f"({sol.message})")
    w1, w2, Q = (float(v) for v in sol.x * scale)
    if not (w1 > 0.0 and w2 > 0.0 and Q > 0.0):
        raise ComputationError(f"runaway at fallhead {fallhead:g} m: no runaway in the turbine "
                               f"direction (omega1={w1:g}, omega2={w2:g} rad/s, Q={Q:g} m³/s)")
    if mode == "pump":
        return -w1, -w2, -Q
    return w1, w2, Q
