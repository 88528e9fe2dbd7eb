"""The closed-loop simulation of the synthetic tests: drivetrains side by side at 1 kHz.

Every test is a closed-loop simulation of one or two drivetrains (:mod:`rptcal.synth.drivetrain`,
the true physics of :mod:`rptcal.synth.rig_model`), advanced with the project's one integrator
(:func:`rptcal.integrator.rk4_kernel`, the kernel form of :func:`~rptcal.integrator.rk4_step`) at
a sub-step of ``dt/substeps`` (0.25 ms by default) and sampled at the 1 kHz of the acquisition;
the samples are then measured (:mod:`rptcal.synth.measured_log`).

Speed control is a discrete PI controller at 1 kHz (``K_p = 2·ω_n·J``, ``K_i = ω_n²·J``, i.e. two
real poles at ``−ω_n``), with the drive's own speed estimate (true speed plus 0.01 rad/s white
noise) as feedback and clamping anti-windup at the torque limit.

The loop is a kernel (:func:`rptcal.integrator.kernel`): compiled by numba it takes a few seconds
for the whole synthetic dataset, and it gives the very bits of the numpy form it replaced (which
advanced all runs as one state vector): the same operations in the same order, with numpy's own
elementary functions (:mod:`rptcal.synth.kernel_math`). Each run only depends on its own
parameters, program and feedback noise, so the runs are simulated one by one, each for its own
samples (a run shorter than the longest is not carried on to the end), and shared out among the
worker threads (:func:`rptcal.cores.worker_pool`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent import futures
from dataclasses import dataclass

import numpy as np

from rptcal.cores import usable_cores, worker_pool
from rptcal.errors import ComputationError
from rptcal.integrator import kernel, kernel_backend, kernel_buffer, rk4_kernel
from rptcal.synth.drivetrain import DrivetrainRun
from rptcal.synth.dtc_drive import DTC_FIELDS, DtcDrive, estimator_error_kernel
from rptcal.synth.kernel_math import tanh

__all__ = ["SimulationResult", "simulate", "may_use_workers"]

ProgressFn = Callable[[int, int], None]

# one run's parameter row: friction, cogging, inertia, lags, the actuator targets held over a
# sample (written by the controller), speed control, and from _DRIVE on its DTC drive
(_ALPHA, _BETA, _GAMMA, _S_AMP, _S_INV, _DRIFT, _DRIFT_T0, _COG_AMP, _COG_N, _COG_PHASE,
 _INERTIA_INV, _INV_LAG_A, _INV_LAG_B, _TARGET_A, _TARGET_B, _INV_WIDTH, _WITH_STRIBECK,
 _WITH_DRIFT, _KP, _KI, _PI_A, _IS_DTC, _LENGTH, _INTEGRATOR, _DRIVE) = range(25)
_ROW = _DRIVE + len(DTC_FIELDS)
#: One run's state buffer: θ, ω, τ_A, τ_B, then the 5·4 scratch values of the RK4 step.
_STATE = 24


def may_use_workers() -> bool:
    """Whether this thread may hand work to the worker threads and wait for it.

    Not from one of them (:func:`rptcal.cores.worker_pool`: its tasks must not wait for other
    tasks of it), e.g. when the synthetic datasets are made inside a sweep's worker.
    """
    return not threading.current_thread().name.startswith("rptcal-worker")


@dataclass
class SimulationResult:
    """True signals at the nominal sample instants ``k·dt``, one column per drivetrain run.

    Rows past a run's own program (a run shorter than the longest) are not simulated: NaN.
    The arrays are in column order (each run's column contiguous).

    Attributes
    ----------
    dt : float
        Sample period [s].
    theta, omega : numpy.ndarray
        Shaft angle [rad] and speed [rad/s], shape (n_samples, n_runs).
    torque_a, torque_b : numpy.ndarray
        Actuator torques [N·m].
    command_a : numpy.ndarray
        The command sent to actuator A (``tau_set`` of the log) [N·m].
    command_b : numpy.ndarray or None
        The command sent to actuator B (``tau_set`` of a log whose AF-PMSM steps) [N·m].
    """

    dt: float
    theta: np.ndarray
    omega: np.ndarray
    torque_a: np.ndarray
    torque_b: np.ndarray
    command_a: np.ndarray
    command_b: np.ndarray | None = None


@kernel
def drivetrain_derivative(t, S, xo, P, do):
    """d/dt of one run's state ``θ, ω, τ_A, τ_B`` (:mod:`rptcal.synth.drivetrain`).

    Parameters
    ----------
    t : float
        Time, for the friction drift [s].
    S : buffer
        State ``S[xo:xo+4]``: θ [rad], ω [rad/s], τ_A, τ_B [N·m]; the derivatives are written to
        ``S[do:do+4]``.
    xo, do : int
        Offsets of the state and of its derivative in ``S``.
    P : buffer
        The run's parameter row (friction with its smooth sign, Stribeck term and drift,
        cogging, 1/J, the actuators' 1/lag and the targets they follow over this sample).
    """
    w = S[xo + 1]
    sgn = tanh(w * P[_INV_WIDTH])
    fr = w * (P[_ALPHA] + P[_GAMMA] * abs(w)) + P[_BETA] * sgn
    if P[_WITH_STRIBECK] != 0.0:
        v = w * P[_S_INV]
        fr = fr + P[_S_AMP] * math.exp(-(v * v)) * sgn
    if P[_WITH_DRIFT] != 0.0:
        fr = fr * (1.0 + P[_DRIFT] * (t - P[_DRIFT_T0]))
    cog = P[_COG_AMP] * math.sin(P[_COG_N] * S[xo] + P[_COG_PHASE])
    S[do] = w
    S[do + 1] = (S[xo + 2] + S[xo + 3] - fr - cog) * P[_INERTIA_INV]
    S[do + 2] = (P[_TARGET_A] - S[xo + 2]) * P[_INV_LAG_A]
    S[do + 3] = (P[_TARGET_B] - S[xo + 3]) * P[_INV_LAG_B]


_rk4 = rk4_kernel(drivetrain_derivative)


@kernel
def advance_runs(k0, k1, dt, substeps, limit, runs, P, S, noise, omega_ref, pi_on, setpoint_a,
                 setpoint_b, enable_a, theta, omega, torque_a, torque_b, command_a, command_b):
    """Simulate samples ``k0 … k1−1`` of the runs ``runs`` (each up to its own length).

    Per sample: record the state, run the PI speed controller (clamping anti-windup) on the
    noisy speed, form the actuator commands (the DTC drive's steady air-gap torque for a DTC
    actuator A), then ``substeps`` RK4 steps with the targets held.

    Parameters
    ----------
    k0, k1 : int
        Sample range [-].
    dt : float
        Sample period [s].
    substeps : int
        RK4 sub-steps per sample [-].
    limit : float
        Speed-controller output clamp [N·m].
    runs : sequence of int
        Columns to advance.
    P, S : buffers
        Parameter row and state buffer of every run (``P[j]``, ``S[j]``).
    noise : 2-D array
        Speed feedback noise of samples ``k0 …`` (row ``k − k0``) [rad/s].
    omega_ref, pi_on, setpoint_a, setpoint_b, enable_a : 2-D arrays
        The programs, one column per run.
    theta, omega, torque_a, torque_b, command_a, command_b : 2-D arrays
        Records, written at ``[k, j]``.
    """
    h = dt / substeps
    for m in range(len(runs)):
        j = runs[m]
        p = P[j]
        s = S[j]
        stop = min(k1, int(p[_LENGTH]))
        for k in range(k0, stop):
            w = s[1]
            theta[k, j] = s[0]
            omega[k, j] = w
            torque_a[k, j] = s[2]
            torque_b[k, j] = s[3]
            on = pi_on[k, j]
            err = omega_ref[k, j] - (w + noise[k - k0, j])
            raw = p[_KP] * err + p[_INTEGRATOR]
            u = min(max(raw, -limit), limit)
            windup = (raw > limit and err > 0.0) or (raw < -limit and err < 0.0)
            if on and not windup:
                p[_INTEGRATOR] = p[_INTEGRATOR] + p[_KI] * err * dt
            if not on:
                u = 0.0
            pi_a = p[_PI_A] != 0.0
            cmd_a = u if (pi_a and on) else setpoint_a[k, j]
            cmd_b = u if (on and not pi_a) else setpoint_b[k, j]
            command_a[k, j] = cmd_a
            command_b[k, j] = cmd_b
            if p[_IS_DTC] == 0.0:
                p[_TARGET_A] = cmd_a
            elif enable_a[k, j]:
                p[_TARGET_A] = cmd_a + estimator_error_kernel(cmd_a, w, p, _DRIVE)
            else:
                p[_TARGET_A] = 0.0
            p[_TARGET_B] = cmd_b
            t = k * dt
            for i in range(substeps):
                _rk4(t + i * h, h, p, s, 0, 4, 4)


def _rows(runs: list[DrivetrainRun], stop_width: float) -> np.ndarray:
    """The parameter rows of the runs (see the ``_ALPHA …`` layout above)."""
    P = np.zeros((len(runs), _ROW))
    fric = [r.friction for r in runs]
    inertia = np.array([float(r.inertia) for r in runs])
    beta = np.array([f.beta for f in fric])
    s_amp = np.array([r.stribeck[0] for r in runs]) * beta
    drift = np.array([float(r.drift) for r in runs])
    bw = np.array([float(r.bandwidth) for r in runs])
    P[:, _ALPHA] = [f.alpha for f in fric]
    P[:, _BETA] = beta
    P[:, _GAMMA] = [f.gamma for f in fric]
    P[:, _S_AMP] = s_amp
    P[:, _S_INV] = 1.0 / np.array([r.stribeck[1] for r in runs])
    P[:, _DRIFT] = drift
    P[:, _DRIFT_T0] = [float(r.drift_t0) for r in runs]
    P[:, _COG_AMP] = [r.cogging_b.amplitude for r in runs]
    P[:, _COG_N] = [r.cogging_b.periods_per_rev for r in runs]
    P[:, _COG_PHASE] = [r.cogging_b.phase for r in runs]
    P[:, _INERTIA_INV] = 1.0 / inertia
    P[:, _INV_LAG_A] = 1.0 / np.array([float(r.lag_a) for r in runs])
    P[:, _INV_LAG_B] = 1.0 / np.array([float(r.lag_b) for r in runs])
    P[:, _INV_WIDTH] = 1.0 / stop_width
    # the Stribeck term and the drift are evaluated for every run once any run has one
    P[:, _WITH_STRIBECK] = float(np.any(s_amp))
    P[:, _WITH_DRIFT] = float(np.any(drift))
    P[:, _KP] = 2.0 * bw * inertia
    P[:, _KI] = bw * bw * inertia
    P[:, _PI_A] = [float(r.pi_actuator == "a") for r in runs]
    P[:, _IS_DTC] = [float(r.dtc is not None) for r in runs]
    P[:, _LENGTH] = [r.n_samples for r in runs]
    P[:, _INTEGRATOR] = [float(r.integrator0) for r in runs]
    P[:, _DRIVE:] = [(r.dtc if r.dtc is not None else DtcDrive()).params for r in runs]
    return P


def _program(runs: list[DrivetrainRun], attr: str, n_samples: int, dtype) -> np.ndarray:
    """One program of every run as columns (each run's own samples; its last value after)."""
    out = np.empty((n_samples, len(runs)), dtype=dtype, order="F")
    for j, r in enumerate(runs):
        a = getattr(r, attr)
        if a is None:       # no command of actuator B: 0
            out[:, j] = 0
            continue
        out[: a.size, j] = a
        out[a.size:, j] = a[-1]
    return out


def simulate(runs: list[DrivetrainRun], *, dt: float, substeps: int, stop_width: float,
             torque_limit: float, feedback_noise: float, rng: np.random.Generator,
             progress: ProgressFn | None = None) -> SimulationResult:
    """Simulate drivetrains side by side, each with its PI loop (module docstring).

    Each run is simulated for its own samples; the result has the rows of the longest, and a
    shorter run's rows past its end are NaN (not simulated, never logged).

    Parameters
    ----------
    runs : list of DrivetrainRun
        The drivetrains.
    dt : float
        Control and sample period [s].
    substeps : int
        RK4 sub-steps per period [-].
    stop_width : float
        Width of the smooth sign of the friction [rad/s].
    torque_limit : float
        Speed-controller output clamp [N·m].
    feedback_noise : float
        Std of the controllers' speed feedback noise [rad/s].
    rng : numpy.random.Generator
        Random source of the feedback noise (drawn for every run and sample, in blocks of 1 s:
        the same draws whatever the runs' lengths).
    progress : callable, optional
        ``progress(done, total)`` after each simulated second.

    Returns
    -------
    SimulationResult
    """
    n = len(runs)
    n_samples = max(r.n_samples for r in runs)
    compiled = kernel_backend() == "numba"
    P = _rows(runs, stop_width)
    S = np.zeros((n, _STATE))
    S[:, 1] = [float(r.omega0) for r in runs]
    S[:, 2] = [float(r.torque_a0) for r in runs]
    S[:, 3] = [float(r.torque_b0) for r in runs]
    if not compiled:
        P = [kernel_buffer(row) for row in P]
        S = [kernel_buffer(row) for row in S]
    programs = [_program(runs, name, n_samples, dtype) for name, dtype in (
        ("omega_ref", float), ("pi_on", bool), ("setpoint_a", float), ("setpoint_b", float),
        ("enable_a", bool))]
    records = [np.empty((n_samples, n), order="F") for _ in range(6)]
    lengths = np.array([r.n_samples for r in runs])
    groups = max(1, min(usable_cores(), n)) if compiled and may_use_workers() else 1
    chunk = max(1, int(round(1.0 / dt)))
    for c0 in range(0, n_samples, chunk):
        c1 = min(c0 + chunk, n_samples)
        noise = rng.normal(0.0, feedback_noise, (c1 - c0, n))
        active = np.flatnonzero(lengths > c0)
        parts = [np.ascontiguousarray(active[g::groups]) for g in range(min(groups, active.size))]

        def advance(part, c0=c0, c1=c1, noise=noise):
            advance_runs(c0, c1, dt, substeps, torque_limit, part, P, S, noise, *programs,
                         *records)

        pending = [worker_pool().submit(advance, part) for part in parts[1:]]
        try:
            advance(parts[0])
        finally:
            futures.wait(pending)
        for job in pending:
            job.result()
        if not all(math.isfinite(S[j][i]) for j in active for i in range(4)):
            raise ComputationError("synthetic rig simulation diverged (non-finite state)")
        if progress is not None:
            progress(c1, n_samples)
    for rec in records:
        for j, length in enumerate(lengths):
            rec[length:, j] = np.nan
    theta, omega, ta, tb, cmd_a, cmd_b = records
    return SimulationResult(dt=dt, theta=theta, omega=omega, torque_a=ta, torque_b=tb,
                            command_a=cmd_a, command_b=cmd_b)
