"""The load observer of eq. (9): drivetrain load torque from the encoder angle and the shaft torque.

Why not dω/dt
-------------
Eq. (9) adds (J_b − J_a)·dω/dt to the emulated torque. Inside the AF-PMSM's closed speed loop a
*delayed* acceleration estimate acts as negative damping: the correction arrives after the PMSM
torque that caused it and pushes the drivetrain on when the controller already brakes. The
filtered backward difference of :mod:`rptcal.runtime.derivative` needs ≈ 20 ms to suppress the
encoder's count noise, which in a loop with a crossover near 3 Hz costs some 10° of phase margin.

The model-following form
------------------------
The emulator drivetrain (subscript b) obeys ``J_b·dω/dt = τ_d − τ_L`` with τ_d the torque of the
emulating drive (air-gap torque, or the torque at the sensor with a ``shaft`` DTC reference) and τ_L
everything else on the shaft: the AF-PMSM torque τ_m, the friction τ_fb that τ_d does not already
include, cogging. The hydraulic setup (a) obeys eq. (7), ``J_a·dω/dt = τ_h − τ_m − τ_fa``. With
τ_m = τ_L − τ_fb, the drive torque that makes both accelerate alike is ::

    τ_r = τ_L + (J_b/J_a)·(τ_h − τ_L + τ_fb − τ_fa)                       (eq. 9, model following)

— eq. (9) with J_b·dω/dt replaced by τ_r − τ_L. The emulator needs τ_L, not dω/dt, and τ_L can
be estimated with the *known* drive torque as an input: the estimate no longer has to rediscover,
from a noisy differentiated speed, the acceleration that the emulator's own torque causes.

The observer
------------
A steady-state Kalman filter per drivetrain on the state ``x = [θ, ω, τ_L, ρ, b]`` (angle [rad],
speed [rad/s], load [N·m], its rate [N·m/s], the shaft measurement's bias [N·m])::

    dθ/dt = ω,   dω/dt = (τ_d − τ_L)/J_b,   dτ_L/dt = ρ + w_τ,   dρ/dt = w_ρ,   db/dt = w_b

discretised exactly for the sample time with τ_d held at its mean over the sample (the drive's
first-order lag T_d is integrated exactly by the emulator). Measurements:

* the encoder angle θ (from ``theta`` or, with speeds alone, the running sum of the
  count-difference speeds ω_k·Δt, which *is* the count times the angle quantum up to a constant),
  with the variance of uniform quantisation, q²/12, q = 2π/(4·ppr);
* optionally the shaft torque τ_s of the sensor between the IM and the AF-PMSM. On the IM side
  J_im·dω/dt = τ_d − τ_f,IM − τ_s, so τ_s + τ_f,IM − (J_pmsm/J_b)·τ_d = (J_im/J_b)·τ_L (with a
  ``shaft`` DTC reference τ_d is the torque at the sensor and the τ_f,IM term drops); variance
  σ_s² of the sensor noise, plus the slowly varying bias b (sensor zero offset, the DTC residual,
  errors of the IM friction table), a random walk of bandwidth :data:`BIAS_BANDWIDTH`: below it
  the angle sets the load, above it the sensor — a complementary split that no offset can bias.

The process noise intensities follow one bandwidth ω_o = 2π·f_o: the spectral density of w_ρ is
``J_b²·ω_o⁸·r`` and that of w_τ ``J_b²·ω_o⁶·r`` with r = q²/12·Δt the angle noise density, so the
angle-only filter's poles sit near ω_o (a Butterworth-like pattern for a four-integrator chain).

Prediction over the drive's lag
-------------------------------
The drive holds a setpoint over the next sample and answers it through its lag T_d, so the torque
computed now acts, on average, h = T_d + Δt/2 later (an I/O transport delay is inside the lag
that ``calibrate-dtc`` identifies). The emulator therefore uses the load predicted over that
horizon, ``τ_L + h·ρ``, and evaluates the hydraulic model at the speed predicted for then:
the delay between a change of the PMSM torque and the drive's answer cancels to first order
(the transfer function from τ_L to the delivered correction is 1 + O(s²) instead of e^(−s·h)),
which removes the negative damping instead of trading it for noise.
The derivation, its assumptions and the stability margin are in ``docs/inertia-emulation.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rptcal.errors import InputError
from rptcal.integrator import kernel

__all__ = [
    "ObserverDesign",
    "design_observer",
    "OBS_SIZE",
    "pack_observer_block",
    "observer_predict",
    "observer_update",
]

# --- the observer block of the parameter buffer (relative to its offset) ---------------------------
#: Observer states: θ [rad], ω [rad/s], τ_L [N·m], ρ = dτ_L/dt [N·m/s], b (shaft bias) [N·m].
N_STATES = 5
O_A = 0          # 25: A row-major
O_B = 25         # 5: B
O_K1 = 30        # 5: gain, angle only
O_K2 = 35        # 10: gain, angle + shaft torque (row-major 5 × 2)
O_CS = 45        # J_im/J_b (the shaft measurement's coefficient of τ_L)
O_CD = 46        # J_pmsm/J_b (its coefficient of τ_d)
O_LAG = 47       # pole of the drive lag over one sample, exp(−Δt/T_d)
O_LAGMEAN = 48   # (T_d/Δt)·(1 − exp(−Δt/T_d)): weight of the start value in the sample mean
O_HORIZON = 49   # prediction horizon h [s]
O_SHAFT_OK = 50  # 1: the shaft torque may be used (the inertia split is known)
OBS_SIZE = 52
#: Bandwidth of the shaft measurement's bias state [Hz]: below it the angle sets the load, above
#: it the torque sensor (a complementary split that keeps sensor offsets, the DTC residual and
#: friction-table errors out of the load estimate).
BIAS_BANDWIDTH = 0.5


@dataclass(frozen=True)
class ObserverDesign:
    """The discretised model and steady-state Kalman gains of one drivetrain's load observer.

    Attributes
    ----------
    A : numpy.ndarray
        State transition over one sample, 5 × 5.
    B : numpy.ndarray
        Input vector of the drive torque (held over the sample), 5.
    K_angle : numpy.ndarray
        Kalman gain with the angle alone, 5 × 1 (the bias row zero).
    K_shaft : numpy.ndarray
        Kalman gain with the angle and the shaft torque, 5 × 2 (zeros when the shaft torque
        cannot be used).
    poles_angle : numpy.ndarray
        Eigenvalues of (I − K·C)·A with the angle alone (all inside the unit circle).
    """

    A: np.ndarray
    B: np.ndarray
    K_angle: np.ndarray
    K_shaft: np.ndarray
    poles_angle: np.ndarray


def _process_noise(F: np.ndarray, Qc: np.ndarray, dt: float) -> np.ndarray:
    """Exact discrete process noise ∫₀^Δt e^(Fs)·Qc·e^(Fᵀs) ds (Van Loan)."""
    from scipy.linalg import expm

    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = Qc
    M[n:, n:] = F.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    return Phi @ E[:n, n:]


def _kalman_gain(A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Steady-state gain of the filter x⁺ = x⁻ + K·(y − C·x⁻) (predicted covariance from the DARE)."""
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(A.T, C.T, Q, R)
    S = C @ P @ C.T + R
    return P @ C.T @ np.linalg.inv(S)


def design_observer(J_b: float, dt: float, *, bandwidth: float, angle_quantum: float,
                    shaft_noise: float, J_im: float | None) -> ObserverDesign:
    """Discretise the load-observer model and compute its steady-state Kalman gains (cached:
    sweeps build many emulators with the same design; see :func:`_design`)."""
    return _design(float(J_b), float(dt), float(bandwidth), float(angle_quantum),
                   float(shaft_noise), None if J_im is None else float(J_im))


@functools.lru_cache(maxsize=256)
def _design(J_b: float, dt: float, bandwidth: float, angle_quantum: float,
            shaft_noise: float, J_im: float | None) -> ObserverDesign:
    """Discretise the load-observer model and compute its steady-state Kalman gains.

    Parameters
    ----------
    J_b : float
        Emulator drivetrain inertia [kg·m²].
    dt : float
        Sample time [s].
    bandwidth : float
        Observer bandwidth f_o, > 0 [Hz].
    angle_quantum : float
        Encoder angle per count, q = 2π/(4·ppr), > 0 [rad].
    shaft_noise : float
        Standard deviation of the shaft-torque sensor's noise, > 0 [N·m].
    J_im : float or None
        Inertia on the IM side of the torque sensor (None: unknown, the shaft torque is not used)
        [kg·m²].

    Returns
    -------
    ObserverDesign

    Notes
    -----
    The design is computed once per set of inputs and kept in the kernel cache folder
    (:func:`rptcal.kernel_cache.stored_arrays`): its Riccati equation needs scipy.linalg, which
    takes longer to import than a run takes to start.
    """
    for name, v in (("J_b", J_b), ("dt", dt), ("bandwidth", bandwidth),
                    ("angle_quantum", angle_quantum), ("shaft_noise", shaft_noise)):
        if not (math.isfinite(v) and v > 0.0):
            raise InputError(f"load observer: {name} = {v!r} must be a finite number > 0")
    if J_im is not None and not (math.isfinite(J_im) and 0.0 < J_im <= J_b):
        raise InputError(f"load observer: J_im = {J_im!r} must be in (0, J_b = {J_b:g}] kg·m²")
    from rptcal.kernel_cache import stored_arrays

    key = repr((J_b, dt, bandwidth, angle_quantum, shaft_noise, J_im))
    design = stored_arrays("observer", key, lambda: _computed(J_b, dt, bandwidth, angle_quantum,
                                                               shaft_noise, J_im),
                           depends=("scipy",))
    for arr in design.values():
        arr.setflags(write=False)      # the design is cached and shared
    return ObserverDesign(**design)


def _computed(J_b: float, dt: float, bandwidth: float, angle_quantum: float,
              shaft_noise: float, J_im: float | None) -> dict[str, np.ndarray]:
    """The arrays of :class:`ObserverDesign` (the arguments as for :func:`_design`)."""
    J = float(J_b)
    n = N_STATES
    F = np.zeros((n, n))
    F[0, 1] = 1.0
    F[1, 2] = -1.0 / J
    F[2, 3] = 1.0
    A = np.eye(n) + F * dt + F @ F * dt**2 / 2 + F @ F @ F * dt**3 / 6   # F is nilpotent
    B = np.array([dt * dt / (2 * J), dt / J, 0.0, 0.0, 0.0])
    r_angle = angle_quantum**2 / 12.0
    w = 2.0 * math.pi * bandwidth
    dens = r_angle * dt
    r_shaft = shaft_noise**2
    wb = 2.0 * math.pi * BIAS_BANDWIDTH
    Qc = np.diag([0.0, 0.0, J * J * w**6 * dens, J * J * w**8 * dens, wb * wb * r_shaft * dt])
    Q = _process_noise(F, Qc, dt) + np.diag([1e-18, 1e-16, 0.0, 0.0, 0.0])
    # angle alone: the bias is unobservable and irrelevant, leave it out of the filter
    C1 = np.array([[1.0, 0.0, 0.0, 0.0]])
    K1 = np.zeros((n, 1))
    K1[:4] = _kalman_gain(A[:4, :4], C1, Q[:4, :4], np.array([[r_angle]]))
    if J_im is not None:
        C2 = np.array([[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, J_im / J, 0.0, 1.0]])
        K2 = _kalman_gain(A, C2, Q, np.diag([r_angle, r_shaft]))
    else:
        K2 = np.zeros((n, 2))
    poles = np.linalg.eigvals((np.eye(4) - K1[:4] @ C1) @ A[:4, :4])
    return {"A": A, "B": B, "K_angle": K1, "K_shaft": K2, "poles_angle": poles}


def pack_observer_block(pack, design: ObserverDesign, *, J_b: float, J_im: float | None,
                        drive_lag: float, dt: float, horizon: float) -> int:
    """Append one drivetrain's observer block to a parameter buffer; returns its offset.

    Parameters
    ----------
    pack : rptcal.runtime.lookup.Pack
        The buffer under construction.
    design : ObserverDesign
        From :func:`design_observer`.
    J_b, J_im : float
        Drivetrain inertia and its IM side (None: unknown) [kg·m²].
    drive_lag : float
        The drive's torque lag T_d, ≥ 0 [s].
    dt : float
        Sample time [s].
    horizon : float
        Prediction horizon h, ≥ 0 [s].
    """
    block = np.zeros(OBS_SIZE)
    n = N_STATES
    block[O_A:O_A + n * n] = design.A.ravel()
    block[O_B:O_B + n] = design.B
    block[O_K1:O_K1 + n] = design.K_angle.ravel()
    block[O_K2:O_K2 + 2 * n] = design.K_shaft.ravel()
    if J_im is not None:
        block[O_CS] = J_im / J_b
        block[O_CD] = 1.0 - J_im / J_b
        block[O_SHAFT_OK] = 1.0
    if drive_lag > 0.0:
        a = math.exp(-dt / drive_lag)
        block[O_LAG] = a
        block[O_LAGMEAN] = drive_lag / dt * (1.0 - a)
    block[O_HORIZON] = horizon
    return pack.append(block)


@kernel
def observer_predict(P, o, S, x, tau_d_mean):
    """Time update x ← A·x + B·τ̄_d of the state at ``S[x:x+5]`` (block at ``P[o]``).

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the observer block.
    S : buffer
        State buffer, updated in place.
    x : int
        Offset of [θ, ω, τ_L, ρ, b] in ``S``.
    tau_d_mean : float
        Drive torque averaged over the sample [N·m].
    """
    x0 = S[x]
    x1 = S[x + 1]
    x2 = S[x + 2]
    x3 = S[x + 3]
    x4 = S[x + 4]
    for i in range(5):
        r = o + 5 * i
        S[x + i] = (P[r] * x0 + P[r + 1] * x1 + P[r + 2] * x2 + P[r + 3] * x3 + P[r + 4] * x4
                    + P[o + O_B + i] * tau_d_mean)


@kernel
def observer_update(P, o, S, x, theta, shaft, use_shaft):
    """Measurement update with the angle and, if ``use_shaft``, the shaft-torque residual.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the observer block.
    S : buffer
        State buffer, updated in place.
    x : int
        Offset of [θ, ω, τ_L, ρ, b] in ``S``.
    theta : float
        Measured (unwrapped) angle [rad].
    shaft : float
        The shaft measurement reduced to (J_im/J_b)·τ_L + bias [N·m] (ignored unless
        ``use_shaft``).
    use_shaft : bool
        Use the shaft-torque measurement.
    """
    e1 = theta - S[x]
    if use_shaft:
        e2 = shaft - P[o + O_CS] * S[x + 2] - S[x + 4]
        for i in range(5):
            S[x + i] = S[x + i] + P[o + O_K2 + 2 * i] * e1 + P[o + O_K2 + 2 * i + 1] * e2
    else:
        for i in range(4):
            S[x + i] = S[x + i] + P[o + O_K1 + i] * e1
