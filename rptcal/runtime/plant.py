"""The closed-loop models' kernels: the emulator-rig plant and the hydraulic-setup reference.

``rptcal emulate`` (SPEC §6) runs a test case offline twice, under the same speed references and
the same AF-PMSM speed controllers:

**The emulator rig** (subscript b, the plant the emulator drives): per drivetrain one rigid body of
inertia J_b (induction machine, torque sensor and AF-PMSM)::

    J_b·dω/dt = τ_s − τ_f,PMSM(ω) − τ_m

where τ_s is the torque the induction machine delivers at the torque sensor and τ_f,PMSM the
friction beyond the sensor (the bundle's AF-PMSM friction table). The drive answers the setpoint
τ̂* with its measured steady response τ̂* + ε(τ̂*, ω) (the bundle's DTC error map, paper Fig. 8;
without a map, an ideal air-gap torque τ̂* − τ_f,IM(ω)) reached through a first-order lag of time
constant ``drive_lag``. The lag is integrated exactly over each sample (zero-order hold of the
setpoint and of ε at the sample's speed).

**The hydraulic setup** (subscript a, the reference the emulation must follow): the RPT in its
conduit with the same QSS model and water column as the emulator, and per runner::

    J_a·dω/dt = τ_h − τ_m − τ_fa(ω)          (eq. 7)

with τ_h the hydraulic torque (eq. 3) directly and τ_fa eq. (10).

**The AF-PMSMs** of both setups hold the speed references with a PI controller with clamping
anti-windup: ``u = k_p·e + I`` with e = ω_ref − ω_meas, u clamped to ±``torque_max``, and I
integrates k_i·e only while u is not saturated or e drives it back (I itself is kept within
±``torque_max``); the PMSM torque is τ_m = −u (SPEC §1: τ_m brakes when positive). Optional encoder
quantisation: the speed each controller and the emulator see is the count difference of a
quadrature encoder (4·``encoder_ppr`` counts per revolution) over one sample.

After a trip (``trip_at``) τ_m = 0 in both setups while the water keeps acting (pump trip, load
rejection). After the release (``release_at``) τ_m = 0 in both setups and τ_h = 0 in the reference (the
emulator zeroes its own τ_h), so both drivetrains coast down under friction alone (paper §5).

Both models advance with the project's one integrator (:func:`rptcal.integrator.rk4_kernel`) at
the emulator's sample time; all per-step functions are kernels, and they are what this module
defines. The slots of the buffers they work on and the packers that fill them are in
:mod:`rptcal.runtime.plant_layout`, the parameter objects (:class:`EmulatorRig`,
:class:`HydraulicSetup`, :class:`SpeedController`, :class:`Cogging`) in
:mod:`rptcal.runtime.plant_params`; both are re-exported here.
"""

from __future__ import annotations

import math

from rptcal.integrator import kernel, rk4_kernel
from rptcal.runtime.conduit import C_INERTANCE, C_WATER_INERTIA, CON_BASE, head_loss, quasi_static_flow
from rptcal.runtime.correction import friction_table_torque, linear_friction
from rptcal.runtime.lookup import A_N, A_XS, locate, lookup2d_odd
from rptcal.runtime.plant_layout import (
    PL_AIRGAP,
    PL_COG1,
    PL_DECAY,
    PL_DT,
    PL_ERR1,
    PL_ERR2,
    PL_FP1,
    PL_IM1,
    PL_IM2,
    PL_J1,
    PL_JIM1,
    PL_KI1,
    PL_KI2,
    PL_KP1,
    PL_KP2,
    PL_NOISE,
    PL_OFF1,
    PL_QUANTUM,
    PL_TMAX1,
    PL_TMAX2,
    PLANT_BASE,
    PS_BASE,
    PS_C1,
    PS_C2,
    PS_CELL,
    PS_I1,
    PS_RELEASED,
    PS_RNG,
    PS_SCR,
    PS_SH1,
    PS_T0,
    PS_TM1,
    PS_TM2,
    PS_TMA1,
    PS_TMA2,
    PS_TRIPPED,
    PS_TS1,
    PS_TS2,
    PS_TT1,
    PS_TT2,
    PS_WM1,
    PS_X,
    REF_BASE,
    RF_ALPHA1,
    RF_ALPHA2,
    RF_BETA1,
    RF_BETA2,
    RF_J1,
    RF_J2,
    RS_BASE,
    RS_C1,
    RS_I1,
    RS_QGUESS,
    RS_RELEASED,
    RS_SCR,
    RS_T0,
    RS_TH1,
    RS_TH2,
    RS_TM1,
    RS_TM2,
    RS_TMA1,
    RS_TMA2,
    RS_TRIPPED,
    RS_WM1,
    RS_X,
    SIM_SIZE,
    STATE_SIZE,
    pack_plant,
    pack_reference,
)

# the slots the kernels do not read, re-exported (importers of this module name them)
from rptcal.runtime.plant_layout import PL_COG2 as PL_COG2
from rptcal.runtime.plant_layout import PL_FP2 as PL_FP2
from rptcal.runtime.plant_layout import PL_HAVE as PL_HAVE
from rptcal.runtime.plant_layout import PL_J2 as PL_J2
from rptcal.runtime.plant_layout import PL_JIM2 as PL_JIM2
from rptcal.runtime.plant_layout import PL_LAG1 as PL_LAG1
from rptcal.runtime.plant_layout import PL_LAG2 as PL_LAG2
from rptcal.runtime.plant_layout import PL_OFF2 as PL_OFF2
from rptcal.runtime.plant_layout import PL_PMSM_LAG as PL_PMSM_LAG
from rptcal.runtime.plant_layout import PL_SEED as PL_SEED
from rptcal.runtime.plant_layout import PLANT_SIZE as PLANT_SIZE
from rptcal.runtime.plant_layout import PS_I2 as PS_I2
from rptcal.runtime.plant_layout import PS_SH2 as PS_SH2
from rptcal.runtime.plant_layout import PS_SIZE as PS_SIZE
from rptcal.runtime.plant_layout import PS_WM2 as PS_WM2
from rptcal.runtime.plant_layout import REF_SIZE as REF_SIZE
from rptcal.runtime.plant_layout import RS_C2 as RS_C2
from rptcal.runtime.plant_layout import RS_I2 as RS_I2
from rptcal.runtime.plant_layout import RS_SIZE as RS_SIZE
from rptcal.runtime.plant_layout import RS_WM2 as RS_WM2
from rptcal.runtime.plant_params import Cogging, EmulatorRig, HydraulicSetup, SpeedController
from rptcal.runtime.rpt import R_TURBINE, RPT_BASE, operating_point

__all__ = [
    "SpeedController",
    "EmulatorRig",
    "HydraulicSetup",
    "PLANT_BASE",
    "REF_BASE",
    "SIM_SIZE",
    "PS_BASE",
    "RS_BASE",
    "STATE_SIZE",
    "pack_plant",
    "pack_reference",
    "pi_control",
    "encoder_speed",
    "plant_measure",
    "plant_control",
    "plant_advance",
    "reference_measure",
    "reference_control",
    "reference_advance",
    "plant_angles",
    "Cogging",
]


# --- kernels ---------------------------------------------------------------------------------------------

@kernel
def pi_control(kp, ki, tmax, error, integ, dt):
    """PI speed control with clamping anti-windup.

    Parameters
    ----------
    kp, ki : float
        Gains [N·m·s/rad], [N·m/rad].
    tmax : float
        Output limit [N·m].
    error : float
        ω_ref − ω_meas [rad/s].
    integ : float
        Integrator state [N·m].
    dt : float
        Sample time [s].

    Returns
    -------
    (float, float)
        The motoring torque u (τ_m = −u) [N·m] and the new integrator state [N·m].
    """
    u = kp * error + integ
    integrate = True
    if u > tmax:
        u = tmax
        integrate = error < 0.0
    elif u < -tmax:
        u = -tmax
        integrate = error > 0.0
    if integrate:
        integ = integ + ki * error * dt
        if integ > tmax:
            integ = tmax
        elif integ < -tmax:
            integ = -tmax
    return u, integ


@kernel
def encoder_speed(theta, omega, count_prev, quantum, dt):
    """Speed measured by a quadrature encoder over one sample.

    Parameters
    ----------
    theta : float
        Shaft angle now [rad].
    omega : float
        True speed (returned as is when ``quantum`` is 0) [rad/s].
    count_prev : float
        Encoder count at the previous sample.
    quantum : float
        Angle per count [rad]; 0 for an exact measurement.
    dt : float
        Sample time [s].

    Returns
    -------
    (float, float)
        Measured speed [rad/s] and the count now.
    """
    if quantum <= 0.0:
        return omega, 0.0
    count = math.floor(theta / quantum)
    return (count - count_prev) * quantum / dt, count


@kernel
def drive_response(P, o_err, o_im, tau_set, omega):
    """Steady drive torque for the setpoint τ̂ at ω [N·m].

    With sensor-referred error maps (``PL_AIRGAP`` = 0) the torque the sensor reads,
    τ̂ + ε(τ̂, ω) (or τ̂ − τ_f,IM without a map); with air-gap maps the air-gap torque τ̂ + e(τ̂, ω)
    (the IM friction acts apart, in :func:`plant_derivative`).
    """
    if o_err >= 0:
        return tau_set + lookup2d_odd(P, o_err, tau_set, omega)
    if o_im >= 0 and P[PLANT_BASE + PL_AIRGAP] < 0.5:
        return tau_set - friction_table_torque(P, o_im, omega)
    return tau_set


@kernel
def _cell_value(P, o, S, c, x):
    """:func:`rptcal.runtime.lookup.lookup1d` of the table at ``P[o]`` for ``x`` through a cached
    cell: ``S[c:c+5]`` = the cell's range [lo, hi) (±inf at the ends, which extrapolate), its
    value and slope and its left breakpoint. A lookup in the cached cell costs two comparisons;
    else the cell is located and cached. The same numbers as ``lookup1d`` (the cell is the one
    :func:`rptcal.runtime.lookup.locate` finds, the formula the same)."""
    if S[c] <= x < S[c + 1]:
        return S[c + 2] + S[c + 3] * (x - S[c + 4])
    oa = int(P[o])
    k = locate(P, oa, x)
    xs = int(P[oa + A_XS])
    xk = P[xs + k]
    S[c] = -math.inf if k == 0 else xk
    S[c + 1] = math.inf if k == int(P[oa + A_N]) - 2 else P[xs + k + 1]
    S[c + 2] = P[int(P[o + 1]) + k]
    S[c + 3] = P[int(P[o + 2]) + k]
    S[c + 4] = xk
    return S[c + 2] + S[c + 3] * (x - xk)


@kernel
def _friction_cached(P, o, S, c, omega):
    """:func:`rptcal.runtime.correction.friction_table_torque` (odd continuation included)
    through the cached cell ``S[c:c+5]`` of :func:`_cell_value` [N·m]."""
    if P[o + 3] > 0.5:
        if omega > 0.0:
            return _cell_value(P, o, S, c, omega)
        if omega < 0.0:
            return -_cell_value(P, o, S, c, -omega)
        return 0.0
    return _cell_value(P, o, S, c, omega)


@kernel
def _lagged(target, start, decay):
    """First-order lag from ``start`` towards ``target``: ``decay`` = exp(−s/lag) after time s
    (0 without a lag), exact."""
    return target + (start - target) * decay


@kernel
def _stage(P, s):
    """Which of the times 0, Δt/2, Δt into the sample ``s`` [s] is (0, 1, 2): the times at
    which RK4 evaluates the derivative, whose lag factors are in the ``PL_DECAY`` slots."""
    dt = P[PLANT_BASE + PL_DT]
    if s < 0.25 * dt:
        return 0
    if s < 0.75 * dt:
        return 1
    return 2


@kernel
def _rig_torques(P, S, stage, theta, omega, i):
    """Drive torque, AF-PMSM torque and the losses of emulator drivetrain ``i`` (0, 1) at the
    time ``stage`` (0, 1, 2: 0, Δt/2, Δt) into the sample: ``(τ_drive, τ_m, τ_f,PMSM + cogging,
    τ_f,IM)`` [N·m]."""
    b = PLANT_BASE
    ts = _lagged(S[PS_BASE + PS_TT1 + i], S[PS_BASE + PS_TS1 + i], P[b + PL_DECAY + 3 * i + stage])
    tm = _lagged(S[PS_BASE + PS_TM1 + i], S[PS_BASE + PS_TMA1 + i], P[b + PL_DECAY + 6 + stage])
    cog = b + PL_COG1 + 3 * i
    pm = _friction_cached(P, int(P[b + PL_FP1 + i]), S, PS_BASE + PS_CELL + 5 * i, omega)
    if P[cog] > 0.0:
        pm = pm + P[cog] * math.sin(P[cog + 1] * theta + P[cog + 2])
    im = 0.0
    if P[b + PL_AIRGAP] > 0.5 and P[b + PL_IM1 + i] >= 0.0:
        im = _friction_cached(P, int(P[b + PL_IM1 + i]), S, PS_BASE + PS_CELL + 10 + 5 * i,
                              omega)
    return ts, tm, pm, im


@kernel
def plant_derivative(t, S, xo, P, do):
    """Emulator rig: ``[θ1, ω1, θ2, ω2]``, J_b·dω/dt = τ_drive − τ_f,IM − τ_f,PMSM − τ_cog − τ_m.

    τ_drive is the drive's torque through its lag (the sensor-referred torque with the bundle's
    error map, so τ_f,IM is then inside it), τ_m the AF-PMSM torque through its lag.
    """
    b = PLANT_BASE
    stage = _stage(P, t - S[PS_BASE + PS_T0])
    for i in range(2):
        th = S[xo + 2 * i]
        w = S[xo + 2 * i + 1]
        ts, tm, pm, im = _rig_torques(P, S, stage, th, w, i)
        S[do + 2 * i] = w
        S[do + 2 * i + 1] = (ts - im - pm - tm) / P[b + PL_J1 + i]


@kernel
def reference_derivative(t, S, xo, P, do):
    """Hydraulic setup: ``[θ1, ω1, θ2, ω2, Q]``, eq. (7) per runner and the water column."""
    r = REF_BASE
    b = PLANT_BASE
    w1 = S[xo + 1]
    w2 = S[xo + 3]
    q = S[xo + 4]
    water = P[CON_BASE + C_WATER_INERTIA] > 0.5
    if not water:
        q, ok = quasi_static_flow(P, w1, w2, S[RS_BASE + RS_QGUESS])
    op = operating_point(P, q, w1, w2)
    th1 = op[9]
    th2 = op[10]
    stage = _stage(P, t - S[RS_BASE + RS_T0])
    if stage == 0:       # the state at the start of the sample: its τ_h for the run's output
        S[RS_BASE + RS_TH1] = th1
        S[RS_BASE + RS_TH2] = th2
    if S[RS_BASE + RS_RELEASED] > 0.5:
        th1 = 0.0
        th2 = 0.0
    decay = P[b + PL_DECAY + 6 + stage]
    tm1 = _lagged(S[RS_BASE + RS_TM1], S[RS_BASE + RS_TMA1], decay)
    tm2 = _lagged(S[RS_BASE + RS_TM2], S[RS_BASE + RS_TMA2], decay)
    S[do] = w1
    S[do + 1] = (th1 - tm1 - linear_friction(P[r + RF_ALPHA1], P[r + RF_BETA1], w1)) / P[r + RF_J1]
    S[do + 2] = w2
    S[do + 3] = (th2 - tm2 - linear_friction(P[r + RF_ALPHA2], P[r + RF_BETA2], w2)) / P[r + RF_J2]
    if water:
        if P[RPT_BASE + R_TURBINE] > 0.5:
            drive = P[CON_BASE] - op[7] - op[8]
        else:
            drive = op[7] + op[8] - P[CON_BASE]
        S[do + 4] = (drive - head_loss(P, q)) / P[CON_BASE + C_INERTANCE]
    else:
        S[do + 4] = 0.0


_plant_step = rk4_kernel(plant_derivative)
_reference_step = rk4_kernel(reference_derivative)


@kernel
def _measure(P, S, x, c, wm):
    """Encoder speeds of a setup whose state [θ1, ω1, θ2, ω2] is at S[x], previous counts at
    S[c], S[c+1]; the speeds are stored at S[wm], S[wm+1] and returned [rad/s]."""
    b = PLANT_BASE
    q = P[b + PL_QUANTUM]
    dt = P[b + PL_DT]
    wm1, c1 = encoder_speed(S[x], S[x + 1], S[c], q, dt)
    wm2, c2 = encoder_speed(S[x + 2], S[x + 3], S[c + 1], q, dt)
    S[c] = c1
    S[c + 1] = c2
    S[wm] = wm1
    S[wm + 1] = wm2
    return wm1, wm2


@kernel
def _uniform(S, slot):
    """Next number in (0, 1) of the Park–Miller generator whose state is ``S[slot]``."""
    x = S[slot]
    if x < 1.0:
        x = 12345.0
    x = _remainder(16807.0 * x, 2147483647.0)
    S[slot] = x
    return x / 2147483647.0


@kernel
def _remainder(y, m):
    """``y % m`` for 0 ≤ y < 2⁵³ and an integer m ≥ 1, bit for bit, without ``fmod`` (a loop in
    the C library, the plant's dearest call): the product of the quotient's floor and m and the
    difference are exact; should the rounded quotient ever floor to a neighbour of the true
    one (it does not for the generator's 16807·x, tests/test_runtime_kernels.py), one
    correction each way puts it right."""
    r = y - math.floor(y / m) * m
    if r < 0.0:
        r = r + m
    elif r >= m:
        r = r - m
    return r


@kernel
def _gauss(S, slot):
    """A standard normal number (Box–Muller on two uniforms of :func:`_uniform`)."""
    u1 = _uniform(S, slot)
    u2 = _uniform(S, slot)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@kernel
def plant_measure(P, S):
    """Encoder speeds of the emulator rig now (stored and returned) [rad/s].

    Also reads the shaft-torque sensors (stored at ``PS_SH1``, ``PS_SH2``): the torque the
    AF-PMSM side takes, J_pmsm·dω/dt + τ_f,PMSM + τ_cog + τ_m, plus the sensor's offset and noise
    (without a known inertia split, the lagged drive torque).
    """
    b = PLANT_BASE
    x = PS_BASE + PS_X
    for i in range(2):
        th = S[x + 2 * i]
        w = S[x + 2 * i + 1]
        ts, tm, pm, im = _rig_torques(P, S, 0, th, w, i)
        jim = P[b + PL_JIM1 + i]
        if jim > 0.0:
            jb = P[b + PL_J1 + i]
            acc = (ts - im - pm - tm) / jb
            shaft = (jb - jim) * acc + pm + tm
        else:
            shaft = ts
        if P[b + PL_NOISE] > 0.0:
            shaft = shaft + P[b + PL_NOISE] * _gauss(S, PS_BASE + PS_RNG)
        S[PS_BASE + PS_SH1 + i] = shaft + P[b + PL_OFF1 + i]
    return _measure(P, S, x, PS_BASE + PS_C1, PS_BASE + PS_WM1)


@kernel
def plant_angles(P, S):
    """The encoder angles of the emulator rig now: count × quantum (the exact angle without an
    encoder) [rad]."""
    q = P[PLANT_BASE + PL_QUANTUM]
    if q > 0.0:
        return S[PS_BASE + PS_C1] * q, S[PS_BASE + PS_C2] * q
    return S[PS_BASE + PS_X], S[PS_BASE + PS_X + 2]


@kernel
def _control(P, S, so, ref1, ref2, wm1, wm2):
    """Both PI controllers on the setup whose integrators are at S[so], S[so+1]."""
    b = PLANT_BASE
    dt = P[b + PL_DT]
    u1, i1 = pi_control(P[b + PL_KP1], P[b + PL_KI1], P[b + PL_TMAX1], ref1 - wm1, S[so], dt)
    u2, i2 = pi_control(P[b + PL_KP2], P[b + PL_KI2], P[b + PL_TMAX2], ref2 - wm2, S[so + 1], dt)
    S[so] = i1
    S[so + 1] = i2
    return -u1, -u2


@kernel
def _pmsm_torques(P, S, stopped, so, wm, tm, ref1, ref2, extra):
    """The AF-PMSM torques τ_m of one setup for this sample: its PI controllers (integrators at
    ``S[so]``) on its measured speeds ``S[wm:wm+2]`` plus the test excitation ``extra``, zero when
    ``stopped`` (after a trip or the release); stored at ``S[tm:tm+2]`` [N·m]."""
    if stopped:
        tm1 = 0.0
        tm2 = 0.0
    else:
        tm1, tm2 = _control(P, S, so, ref1, ref2, S[wm], S[wm + 1])
        tm1 = tm1 + extra
        tm2 = tm2 + extra
    S[tm] = tm1
    S[tm + 1] = tm2
    return tm1, tm2


@kernel
def plant_control(P, S, ref1, ref2, extra):
    """AF-PMSM torques τ_m of the emulator rig for this sample, with the excitation ``extra``
    added; zero after a trip or the release [N·m]."""
    b = PS_BASE
    return _pmsm_torques(P, S, S[b + PS_RELEASED] > 0.5 or S[b + PS_TRIPPED] > 0.5, b + PS_I1,
                         b + PS_WM1, b + PS_TM1, ref1, ref2, extra)


@kernel
def plant_advance(P, S, t, tau_set1, tau_set2):
    """Advance the emulator rig over one sample with the setpoints τ̂* held."""
    b = PLANT_BASE
    dt = P[b + PL_DT]
    x = PS_BASE + PS_X
    S[PS_BASE + PS_TT1] = drive_response(P, int(P[b + PL_ERR1]), int(P[b + PL_IM1]), tau_set1,
                                         S[x + 1])
    S[PS_BASE + PS_TT2] = drive_response(P, int(P[b + PL_ERR2]), int(P[b + PL_IM2]), tau_set2,
                                         S[x + 3])
    S[PS_BASE + PS_T0] = t
    _plant_step(t, dt, P, S, x, 4, PS_BASE + PS_SCR)
    S[PS_BASE + PS_TS1] = _lagged(S[PS_BASE + PS_TT1], S[PS_BASE + PS_TS1], P[b + PL_DECAY + 2])
    S[PS_BASE + PS_TS2] = _lagged(S[PS_BASE + PS_TT2], S[PS_BASE + PS_TS2], P[b + PL_DECAY + 5])
    decay = P[b + PL_DECAY + 8]
    S[PS_BASE + PS_TMA1] = _lagged(S[PS_BASE + PS_TM1], S[PS_BASE + PS_TMA1], decay)
    S[PS_BASE + PS_TMA2] = _lagged(S[PS_BASE + PS_TM2], S[PS_BASE + PS_TMA2], decay)


@kernel
def reference_measure(P, S):
    """Encoder speeds of the hydraulic setup now [rad/s]."""
    return _measure(P, S, RS_BASE + RS_X, RS_BASE + RS_C1, RS_BASE + RS_WM1)


@kernel
def reference_control(P, S, ref1, ref2, extra):
    """AF-PMSM torques τ_m of the hydraulic setup for this sample, with the excitation ``extra``
    added; zero after a trip or the release [N·m]."""
    b = RS_BASE
    return _pmsm_torques(P, S, S[b + RS_RELEASED] > 0.5 or S[b + RS_TRIPPED] > 0.5, b + RS_I1,
                         b + RS_WM1, b + RS_TM1, ref1, ref2, extra)


@kernel
def reference_advance(P, S, t):
    """Advance the hydraulic setup over one sample with τ_m held (through the AF-PMSM lag)."""
    x = RS_BASE + RS_X
    dt = P[PLANT_BASE + PL_DT]
    S[RS_BASE + RS_T0] = t
    _reference_step(t, dt, P, S, x, 5, RS_BASE + RS_SCR)
    decay = P[PLANT_BASE + PL_DECAY + 8]
    S[RS_BASE + RS_TMA1] = _lagged(S[RS_BASE + RS_TM1], S[RS_BASE + RS_TMA1], decay)
    S[RS_BASE + RS_TMA2] = _lagged(S[RS_BASE + RS_TM2], S[RS_BASE + RS_TMA2], decay)
    if P[CON_BASE + C_WATER_INERTIA] < 0.5:
        q, ok = quasi_static_flow(P, S[x + 1], S[x + 3], S[RS_BASE + RS_QGUESS])
        S[x + 4] = q
        S[RS_BASE + RS_QGUESS] = q
