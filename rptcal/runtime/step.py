"""The emulator's step kernel and its two flat buffers (SPEC §6; paper Fig. 3, eq. (1)–(9)).

Every sample the kernel :func:`emulator_step_measured` takes the measured speeds (and optionally
the shaft torques and encoder angles) and returns the torque setpoints of the two drives:

1. safety check of the inputs (finite, |ω| ≤ ``omega_max``), :mod:`rptcal.runtime.safety`;
2. per drivetrain the inertia term's estimate: the load observer (:mod:`rptcal.runtime.observer`)
   or the filtered dω/dt (:mod:`rptcal.runtime.derivative`), and the speed the hydraulic model is
   evaluated at (predicted over the drive's lag with the observer);
3. the flow rate Q: the rigid water column advanced over the sample, or the quasi-static solve
   (:mod:`rptcal.runtime.conduit`);
4. λ1, λ2, ζ → C_h, η → h1, h2 → τ_h1, τ_h2, eq. (1)–(3) (:mod:`rptcal.runtime.rpt`); zero after
   the release;
5. eq. (9) per drivetrain (:mod:`rptcal.runtime.correction`), then the DTC calibration;
6. the drive limits and the λ watchdog; on a fault the last setpoints are ramped to zero.

Buffers
-------
``P`` (parameters) holds the hydraulic blocks, then the emulator block at :data:`EMU_BASE`: shared
slots ``E_*`` and one block per drivetrain at ``EMU_BASE + E_RUNNER + i·ER_SIZE`` with the slots
``ER_*``. ``S`` (state) holds shared slots ``S_*``, the last valid outputs at ``S_OUT`` (``OUT_*``),
one block per drivetrain at ``S_RUNNER + i·SR_SIZE`` (``SR_*``) and the step's speed context at
``S_CTX`` (:func:`rptcal.runtime.rpt.speed_context`, slots ``SC_*``: scratch, rewritten every
step). The code of a drivetrain is written once and called with its index.
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.integrator import kernel, rk4_kernel
from rptcal.runtime.conduit import (
    C_WATER_INERTIA,
    CON_BASE,
    HYDRAULIC_SIZE,
    pack_hydraulics,
    quasi_static_flow,
    quasi_static_flow_at,
    water_column_derivative_at,
)
from rptcal.runtime.correction import (
    calibrated_setpoint,
    friction_table_torque,
    linear_friction,
    model_following_torque,
    runner_torque,
)
from rptcal.runtime.derivative import filter_coefficient, filtered_derivative
from rptcal.runtime.lookup import Pack, pack_table1d, pack_table2d
from rptcal.runtime.observer import (
    O_CD,
    O_HORIZON,
    O_LAG,
    O_LAGMEAN,
    O_SHAFT_OK,
    design_observer,
    observer_predict,
    observer_update,
    pack_observer_block,
)
from rptcal.runtime.options import (
    BANDWIDTH_ANGLE,
    BANDWIDTH_SHAFT,
    EmulatorOptions,
    observer_drive_lag,
)
from rptcal.runtime.rpt import (
    R_Q_MIN,
    RPT_BASE,
    SC_SIZE,
    has_four_quadrant,
    operating_point,
    operating_point_at,
    speed_context_in,
    speed_context_near,
    store_speed_context,
)
from rptcal.runtime.safety import (
    FAULT_LAMBDA,
    FAULT_NONFINITE,
    input_fault,
    limit_setpoint,
    ramp_to_zero,
)

__all__ = [
    "EMU_BASE", "EMULATOR_SIZE", "ES_SIZE", "S_Q", "S_RELEASED", "S_FAULT",
    "HAVE_SHAFT1", "HAVE_SHAFT2", "HAVE_THETA1", "HAVE_THETA2",
    "pack_emulator", "reset_emulator_state", "emulator_step", "emulator_step_measured",
]


# --- the emulator block of the parameter buffer (after the hydraulic blocks) ----------------------
EMU_BASE = HYDRAULIC_SIZE
E_DT = 0             # Δt [s]
E_FILTER_A = 1       # pole of the dω/dt filter sections [-]
E_TORQUE_MAX = 2     # [N·m]
E_STEP_MAX = 3       # torque_rate_max·Δt [N·m]
E_OMEGA_MAX = 4      # [rad/s]
E_LAMBDA_STEPS = 5   # samples outside the stability limits allowed before a trip
E_RAMP_STEP = 6      # fault ramp per step [N·m]
E_ESTIMATOR = 7      # 0: filtered dω/dt (eq. 9 as printed), 1: load observer (model following)
E_RUNNER = 8         # the first drivetrain's block; the second follows at + ER_SIZE
# per drivetrain (relative to its block)
ER_JA = 0            # J_a [kg·m²]
ER_JB = 1            # J_b [kg·m²]
ER_ALPHA = 2         # τ_fa = eq. (10): α [N·m·s]
ER_BETA = 3          # β [N·m]
ER_FB = 4            # offset of the τ_fb table
ER_DTC = 5           # offset of the DTC calibration table (−1: none)
ER_OBS = 6           # offset of the load-observer block (rptcal.runtime.observer)
ER_FI = 7            # offset of the IM friction table (−1: none), for the shaft measurement
ER_AIRGAP = 8        # 1: the drive torque τ_d is an air-gap torque (τ_fb is the whole drivetrain)
ER_SIZE = 12
EMU_SIZE = E_RUNNER + 2 * ER_SIZE
#: Fixed size of an emulator parameter buffer (hydraulic blocks + emulator block).
EMULATOR_SIZE = EMU_BASE + EMU_SIZE

# --- the emulator state buffer (at 0) ---------------------------------------------------------------
S_Q = 0              # water column state [Q, ω1, ω2] (speeds held over the step)
S_SCR = 3            # 15 scratch slots of the integrator
S_FAULT = 18         # latched fault code
S_TOUT = 19          # consecutive samples outside the stability limits
S_RELEASED = 20      # 1: τ_h is zero (coast-down test)
S_STARTED = 21       # 1: the speed history is initialised
S_BUMPLESS = 22      # 1: the next setpoint is not rate-limited
S_RELDONE = 23       # 1: the observers know of the release (the AF-PMSM torque is zero)
S_OUT = 24           # last valid outputs (OUT_*), 14 slots
OUT_Q = 0            # Q [m³/s]
OUT_LAMBDA = 1       # λ1, λ2 [-]
OUT_ZETA = 3         # ζ [-]
OUT_CH = 4           # C_h1, C_h2 [-]
OUT_ETA = 6          # η1, η2 [-]
OUT_H = 8            # h1, h2 [m]
OUT_TAU_H = 10       # τ_h1, τ_h2 [N·m]
OUT_TAU_R = 12       # τ_r1, τ_r2 [N·m]
S_RUNNER = 38        # the first drivetrain's block; the second follows at + SR_SIZE
# per drivetrain (relative to its block)
SR_WP = 0            # previous measured speed [rad/s]
SR_D = 1             # dω/dt estimate [rad/s²]
SR_SET = 2           # last setpoint sent [N·m]
SR_F = 3             # first section of the dω/dt filter [rad/s²]
SR_OX = 4            # load observer state [θ, ω, τ_L, ρ, b] (5 slots)
SR_TD = 9            # the drive torque τ_d the observer assumes now [N·m]
SR_CP = 10           # steady torque the last setpoint will deliver [N·m]
SR_TH = 11           # measured angle (unwrapped, or the running sum of ω·Δt) [rad]
SR_TI = 12           # previous angle input [rad]
SR_THS = 13          # 1: an angle input has been seen
SR_SIZE = 16
S_CTX = S_RUNNER + 2 * SR_SIZE   # the speed context of the step (rpt.SC_*, SC_SIZE slots)
ES_SIZE = S_CTX + SC_SIZE

#: Bits of ``have`` in :func:`emulator_step_measured`: which optional measurements are given.
HAVE_SHAFT1 = 1
HAVE_SHAFT2 = 2
HAVE_THETA1 = 4
HAVE_THETA2 = 8
#: Above this angle the observer's angle and the measured angle are shifted back together [rad].
_THETA_REBASE = 1.0e4


@kernel
def _held_water_column(t, S, xo, P, do):
    """The emulator's water column (:func:`rptcal.runtime.conduit.water_column_derivative`) with
    the speed context of the step kept at ``S[S_CTX]``: the speeds are held over the step, so
    every RK4 stage reuses it (recomputed only where a stage's speeds differ from it bit for bit:
    a held −0.0 becomes +0.0 in the stage states)."""
    water_column_derivative_at(S, xo, P, do, speed_context_in(P, S, S_CTX, S[xo + 1], S[xo + 2]))


_water_column_step = rk4_kernel(_held_water_column)


def _friction_table(pack: Pack, table, name: str) -> int:
    omega = np.asarray(table.omega, dtype=float)
    return pack_table1d(pack, omega, table.tau, name, odd=bool(omega[0] >= 0.0))


def pack_emulator(pack: Pack, params, options: EmulatorOptions) -> None:
    """Fill the hydraulic blocks and the emulator block of a parameter buffer.

    Parameters
    ----------
    pack : Pack
        The buffer under construction, with at least :data:`EMULATOR_SIZE` fixed slots.
    params : rptcal.runtime.params.EmulatorParams
        The emulator's parameters.
    options : EmulatorOptions
        Its runtime options.
    """
    pack_hydraulics(pack, params.rig, params.mode, params.fallhead, params.tables)
    lim = params.rig.limits
    e = EMU_BASE
    dt = options.dt
    pack.set(e + E_DT, dt)
    pack.set(e + E_FILTER_A, filter_coefficient(dt, options.derivative_filter))
    pack.set(e + E_TORQUE_MAX, lim.torque_max)
    pack.set(e + E_STEP_MAX, lim.torque_rate_max * dt)
    pack.set(e + E_OMEGA_MAX, lim.omega_max)
    pack.set(e + E_LAMBDA_STEPS, math.ceil(options.lambda_fault_time / dt - 1e-9))
    ramp = lim.torque_max / options.fault_ramp_time if options.fault_ramp_time > 0 else math.inf
    pack.set(e + E_RAMP_STEP, min(ramp, lim.torque_rate_max) * dt)
    pack.set(e + E_ESTIMATOR, 1.0 if options.estimator == "observer" else 0.0)
    quantum = 2.0 * math.pi / (4.0 * options.encoder_ppr)
    for i in range(2):
        r = f"runner{i + 1}"
        p = e + E_RUNNER + i * ER_SIZE
        pack.set(p + ER_JA, params.J_a[i])
        pack.set(p + ER_JB, params.J_b[i])
        pack.set(p + ER_ALPHA, params.friction_a[i].alpha)
        pack.set(p + ER_BETA, params.friction_a[i].beta)
        pack.set(p + ER_FB, _friction_table(pack, params.friction_b[i], f"{r} tau_fb"))
        cal = params.dtc[i]
        pack.set(p + ER_DTC, -1.0 if cal is None else pack_table2d(
            pack, cal.tau_target, cal.omega, cal.tau_setpoint, f"{r} DTC calibration",
            odd=bool(np.min(cal.omega) >= 0.0)))
        J_im = params.J_im[i] if options.use_shaft_torque else None
        bandwidth = options.observer_bandwidth
        if bandwidth is None:
            bandwidth = BANDWIDTH_SHAFT if J_im is not None else BANDWIDTH_ANGLE
        design = design_observer(params.J_b[i], dt, bandwidth=bandwidth,
                                 angle_quantum=quantum, shaft_noise=options.shaft_noise,
                                 J_im=J_im)
        lag = observer_drive_lag(params, options, i)
        horizon = lag + 0.5 * dt if options.prediction else 0.0
        pack.set(p + ER_OBS, pack_observer_block(pack, design, J_b=params.J_b[i], J_im=J_im,
                                                 drive_lag=lag, dt=dt, horizon=horizon))
        im = params.friction_im[i]
        pack.set(p + ER_FI, -1.0 if im is None else _friction_table(pack, im, f"{r} IM friction"))
        pack.set(p + ER_AIRGAP, 1.0 if params.airgap[i] else 0.0)


def reset_emulator_state(P, S, omega1: float, omega2: float, *, bumpless: bool = False) -> bool:
    """Initialise an emulator state buffer at the given speeds.

    The flow starts at the steady (quasi-static) value for these speeds, the derivative filter at
    zero acceleration, the fault is cleared and the setpoints start at zero; with ``bumpless`` the
    first step's setpoint is not rate-limited and the load observer starts in the steady state of
    these speeds (load = drive torque = the steady eq. (9) torque), for simulations that start in
    steady state.

    Parameters
    ----------
    P, S : buffer
        Parameter and state buffers of the emulator.
    omega1, omega2 : float
        Speeds at the start [rad/s].
    bumpless : bool
        Skip the rate limit on the first step and start the observer in steady state.

    Returns
    -------
    bool
        Whether the start point has a steady flow inside the stability limits.
    """
    for i in range(ES_SIZE):
        S[i] = 0.0
    w1, w2 = float(omega1), float(omega2)
    ok = False
    q = 0.0
    if math.isfinite(w1) and math.isfinite(w2):
        q, ok = quasi_static_flow(P, w1, w2, 0.0)
        _start_speed(S, 0, w1)
        _start_speed(S, 1, w2)
        S[S_STARTED] = 1.0
    S[S_Q] = float(q) if has_four_quadrant(P) else max(float(q), float(P[RPT_BASE + R_Q_MIN]))
    S[S_BUMPLESS] = 1.0 if bumpless else 0.0
    if bumpless and S[S_STARTED] > 0.5:
        steady_load(P, S, w1, w2)
    return bool(ok)


@kernel
def _start_speed(S, i, omega):
    """The speed history and the observer's speed of drivetrain ``i`` at ``omega``."""
    s = S_RUNNER + i * SR_SIZE
    S[s + SR_WP] = omega
    S[s + SR_OX + 1] = omega


@kernel
def _steady_torque(P, i, tau_h, omega):
    """The steady eq. (9) torque of drivetrain ``i``: τ_h + τ_fb − τ_fa [N·m]."""
    p = EMU_BASE + E_RUNNER + i * ER_SIZE
    return tau_h + (friction_table_torque(P, int(P[p + ER_FB]), omega)
                    - linear_friction(P[p + ER_ALPHA], P[p + ER_BETA], omega))


@kernel
def steady_load(P, S, omega1, omega2):
    """Put the load observers in the steady state of these speeds: τ_L = τ_d = steady τ_r."""
    op = operating_point(P, S[S_Q], omega1, omega2)
    t1 = _steady_torque(P, 0, op[9], omega1)
    t2 = _steady_torque(P, 1, op[10], omega2)
    if math.isfinite(t1) and math.isfinite(t2):
        for i in range(2):
            s = S_RUNNER + i * SR_SIZE
            t = t1 if i == 0 else t2
            S[s + SR_OX + 2] = t
            S[s + SR_TD] = t
            S[s + SR_CP] = t


@kernel
def _angle(S, s, omega, theta, use_theta, dt):
    """The measured angle of the drivetrain whose state block is at ``S[s]`` now: the unwrapped
    ``theta`` or, without it, the sum of ω·Δt [rad]."""
    if use_theta:
        if S[s + SR_THS] > 0.5:
            d = theta - S[s + SR_TI]
            d = d - 2.0 * math.pi * math.floor(d / (2.0 * math.pi) + 0.5)
            S[s + SR_TH] = S[s + SR_TH] + d
        else:
            S[s + SR_THS] = 1.0
            S[s + SR_TH] = S[s + SR_TH] + omega * dt
        S[s + SR_TI] = theta
    else:
        S[s + SR_TH] = S[s + SR_TH] + omega * dt
    return S[s + SR_TH]


@kernel
def _observe(P, o, S, s, theta, shaft, use_shaft, tau_fim):
    """One sample of a drivetrain's load observer: drive lag, time and measurement update.

    ``s`` is the drivetrain's state block, ``shaft`` the measured shaft torque [N·m] (used if
    ``use_shaft``), ``tau_fim`` the IM friction to add to it (0 with a shaft-referred drive
    torque) [N·m]. Returns the shift by which the angles were rebased [rad].
    """
    ox = s + SR_OX
    c = S[s + SR_CP]
    td = S[s + SR_TD]
    mean = c + (td - c) * P[o + O_LAGMEAN]
    S[s + SR_TD] = c + (td - c) * P[o + O_LAG]
    observer_predict(P, o, S, ox, mean)
    y2 = 0.0
    if use_shaft:
        y2 = shaft + tau_fim - P[o + O_CD] * S[s + SR_TD]
    observer_update(P, o, S, ox, theta, y2, use_shaft)
    if abs(S[ox]) > _THETA_REBASE:
        shift = S[ox]
        S[ox] = 0.0
        return shift
    return 0.0


@kernel
def _estimate(P, S, i, omega, tau_shaft, theta, use_shaft, use_theta, observer):
    """The inertia term's estimate of drivetrain ``i``.

    Returns ``(ω_model, dω/dt, filter section)``: the speed the hydraulic model and the friction
    terms are evaluated at [rad/s] (with the observer: predicted a horizon h later, when the
    torques computed now act, docs/inertia-emulation.md §3), the acceleration [rad/s²] and the
    new first section of the dω/dt filter (stored by the caller once the step is valid).
    """
    e = EMU_BASE
    p = e + E_RUNNER + i * ER_SIZE
    s = S_RUNNER + i * SR_SIZE
    dt = P[e + E_DT]
    f, d = filtered_derivative(S[s + SR_F], S[s + SR_D], omega, S[s + SR_WP], dt,
                               P[e + E_FILTER_A])
    w = omega
    if observer:
        o = int(P[p + ER_OBS])
        th = _angle(S, s, omega, theta, use_theta, dt)
        sh = use_shaft and P[o + O_SHAFT_OK] > 0.5
        fim = 0.0
        if sh and P[p + ER_AIRGAP] > 0.5 and P[p + ER_FI] >= 0.0:
            fim = friction_table_torque(P, int(P[p + ER_FI]), omega)
        S[s + SR_TH] = S[s + SR_TH] - _observe(P, o, S, s, th, tau_shaft, sh, fim)
        d = (S[s + SR_TD] - S[s + SR_OX + 2]) / P[p + ER_JB]
        w = S[s + SR_OX + 1] + P[o + O_HORIZON] * d
    return w, d, f


@kernel
def _drive_torque(P, S, i, tau_h, omega, d, tau_fb, observer):
    """Eq. (9) for drivetrain ``i``: the drive torque τ_r [N·m] (model following with the load
    observer, else with the filtered dω/dt ``d``)."""
    p = EMU_BASE + E_RUNNER + i * ER_SIZE
    fa = linear_friction(P[p + ER_ALPHA], P[p + ER_BETA], omega)
    if observer:
        s = S_RUNNER + i * SR_SIZE
        o = int(P[p + ER_OBS])
        return model_following_torque(tau_h, P[p + ER_JA], P[p + ER_JB],
                                      S[s + SR_OX + 2] + P[o + O_HORIZON] * S[s + SR_OX + 3],
                                      tau_fb, fa)
    return runner_torque(tau_h, P[p + ER_JA], P[p + ER_JB], d, tau_fb, fa)


@kernel
def _send(P, S, i, c, tau_r, fault, step):
    """The setpoint sent to drive ``i``: ramped to zero on a fault, else the calibrated ``c``
    within the limits; remembers what it will deliver for the observer [N·m]."""
    e = EMU_BASE
    s = S_RUNNER + i * SR_SIZE
    last = S[s + SR_SET]
    if fault != 0:
        out = ramp_to_zero(last, P[e + E_RAMP_STEP])
        S[s + SR_CP] = out
    else:
        out = limit_setpoint(c, last, P[e + E_TORQUE_MAX], step)
        # the steady torque this setpoint delivers, in the terms of τ_r (calibration slope ≈ 1)
        S[s + SR_CP] = tau_r + (out - c)
    S[s + SR_SET] = out
    return out


@kernel
def emulator_step(P, S, omega1, omega2):
    """One emulator sample from the measured speeds alone (see :func:`emulator_step_measured`)."""
    return emulator_step_measured(P, S, omega1, omega2, 0.0, 0.0, 0.0, 0.0, 0)


@kernel
def emulator_step_measured(P, S, omega1, omega2, tau_shaft1, tau_shaft2, theta1, theta2, have):
    """One emulator sample: measured speeds (and optionally shaft torques, angles) → setpoints.

    Parameters
    ----------
    P : buffer
        Parameter buffer (:func:`pack_emulator`).
    S : buffer
        State buffer (:func:`reset_emulator_state`), updated in place.
    omega1, omega2 : float
        Measured runner speeds [rad/s] (count difference over the last sample).
    tau_shaft1, tau_shaft2 : float
        Measured shaft torques, positive when the IM drives the AF-PMSM [N·m].
    theta1, theta2 : float
        Encoder angles, wrapped or unwrapped [rad].
    have : int
        Which of the optional inputs are given: bits :data:`HAVE_SHAFT1`, :data:`HAVE_SHAFT2`,
        :data:`HAVE_THETA1`, :data:`HAVE_THETA2`.

    Returns
    -------
    tuple
        ``(tau_set1, tau_set2, Q, lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2, h1, h2,
        tau_h1, tau_h2, tau_r1, tau_r2, domega1, domega2, inside, fault, extrapolated)``, the
        units of :class:`rptcal.runtime.emulator.EmulatorState`; the setpoints [N·m] are always
        finite and within the limits. ``inside``: the operating point is described (inside the
        stability limits, or by the four-quadrant tables); ``extrapolated``: the warning state,
        the four-quadrant lookup used nodes outside every CFD run.
    """
    e = EMU_BASE
    s1 = S_RUNNER
    s2 = S_RUNNER + SR_SIZE
    dt = P[e + E_DT]
    code = input_fault(omega1, omega2, P[e + E_OMEGA_MAX])
    use_s1 = (have & HAVE_SHAFT1) != 0
    use_s2 = (have & HAVE_SHAFT2) != 0
    use_t1 = (have & HAVE_THETA1) != 0
    use_t2 = (have & HAVE_THETA2) != 0
    if ((use_s1 and not math.isfinite(tau_shaft1)) or (use_s2 and not math.isfinite(tau_shaft2))
            or (use_t1 and not math.isfinite(theta1)) or (use_t2 and not math.isfinite(theta2))):
        code = code | FAULT_NONFINITE
    observer = P[e + E_ESTIMATOR] > 0.5
    inside = False
    extrap = False
    d1 = S[s1 + SR_D]
    d2 = S[s2 + SR_D]
    c1 = 0.0
    c2 = 0.0
    tr1 = 0.0
    tr2 = 0.0
    if code & FAULT_NONFINITE == 0:
        if S[S_STARTED] < 0.5:
            _start_speed(S, 0, omega1)
            _start_speed(S, 1, omega2)
            S[S_STARTED] = 1.0
        # 2. the inertia term: filtered dω/dt, or the load observers
        wq1, d1, f1 = _estimate(P, S, 0, omega1, tau_shaft1, theta1, use_s1, use_t1, observer)
        wq2, d2, f2 = _estimate(P, S, 1, omega2, tau_shaft2, theta2, use_s2, use_t2, observer)
        # 3. flow rate (sc: the model's parts that depend on the held speeds alone, computed
        # once for the RK4 stages or the solve's iterations and the operating point)
        q_old = S[S_Q]
        sc = speed_context_near(P, wq1, wq2, q_old)
        store_speed_context(S, S_CTX, sc)
        if P[CON_BASE + C_WATER_INERTIA] > 0.5:
            S[S_Q + 1] = wq1
            S[S_Q + 2] = wq2
            _water_column_step(0.0, dt, P, S, S_Q, 3, S_SCR)
            q = S[S_Q]
        else:
            q, ok = quasi_static_flow_at(P, sc, q_old)
        qmin = P[RPT_BASE + R_Q_MIN]
        if not math.isfinite(q):
            q = q_old
            code = code | FAULT_NONFINITE
        elif q < qmin and not has_four_quadrant(P):
            q = qmin
        S[S_Q] = q
        # 4. QSS RPT model
        (lam1, lam2, zeta, ch1, ch2, eta1, eta2, h1, h2, th1, th2,
         inside, extrap) = operating_point_at(P, q, sc)
        released = S[S_RELEASED] > 0.5
        if released:
            extrap = False
            th1 = 0.0
            th2 = 0.0
        # 5. eq. (9)
        fb1 = friction_table_torque(P, int(P[e + E_RUNNER + ER_FB]), wq1)
        fb2 = friction_table_torque(P, int(P[e + E_RUNNER + ER_SIZE + ER_FB]), wq2)
        if released and observer and S[S_RELDONE] < 0.5:
            # the release sets the AF-PMSM torque to zero: a known step of the load, which the
            # observers take at once instead of discovering it from the angle
            S[S_RELDONE] = 1.0
            S[s1 + SR_OX + 2] = fb1
            S[s1 + SR_OX + 3] = 0.0
            S[s2 + SR_OX + 2] = fb2
            S[s2 + SR_OX + 3] = 0.0
        tr1 = _drive_torque(P, S, 0, th1, wq1, d1, fb1, observer)
        tr2 = _drive_torque(P, S, 1, th2, wq2, d2, fb2, observer)
        # 6. DTC calibration
        c1 = calibrated_setpoint(P, int(P[e + E_RUNNER + ER_DTC]), tr1, wq1)
        c2 = calibrated_setpoint(P, int(P[e + E_RUNNER + ER_SIZE + ER_DTC]), tr2, wq2)
        if not (math.isfinite(c1) and math.isfinite(c2) and math.isfinite(d1)
                and math.isfinite(d2)):
            code = code | FAULT_NONFINITE
        else:
            S[s1 + SR_WP] = omega1
            S[s2 + SR_WP] = omega2
            S[s1 + SR_F] = f1
            S[s2 + SR_F] = f2
            S[s1 + SR_D] = d1
            S[s2 + SR_D] = d2
            o = S_OUT
            S[o + OUT_Q] = q
            S[o + OUT_LAMBDA] = lam1
            S[o + OUT_LAMBDA + 1] = lam2
            S[o + OUT_ZETA] = zeta
            S[o + OUT_CH] = ch1
            S[o + OUT_CH + 1] = ch2
            S[o + OUT_ETA] = eta1
            S[o + OUT_ETA + 1] = eta2
            S[o + OUT_H] = h1
            S[o + OUT_H + 1] = h2
            S[o + OUT_TAU_H] = th1
            S[o + OUT_TAU_H + 1] = th2
            S[o + OUT_TAU_R] = tr1
            S[o + OUT_TAU_R + 1] = tr2
        # λ watchdog (off after the release: τ_h is no longer used)
        if inside or released:
            S[S_TOUT] = 0.0
        else:
            S[S_TOUT] = S[S_TOUT] + 1.0
            if S[S_TOUT] > P[e + E_LAMBDA_STEPS]:
                code = code | FAULT_LAMBDA
    fault = int(S[S_FAULT]) | code
    S[S_FAULT] = float(fault)
    step = P[e + E_STEP_MAX]
    if fault == 0 and S[S_BUMPLESS] > 0.5:
        step = math.inf
        S[S_BUMPLESS] = 0.0
    set1 = _send(P, S, 0, c1, tr1, fault, step)
    set2 = _send(P, S, 1, c2, tr2, fault, step)
    o = S_OUT
    return (set1, set2, S[o], S[o + 1], S[o + 2], S[o + 3], S[o + 4], S[o + 5], S[o + 6],
            S[o + 7], S[o + 8], S[o + 9], S[o + 10], S[o + 11], S[o + 12], S[o + 13],
            S[s1 + SR_D], S[s2 + SR_D], inside, fault, extrap)
