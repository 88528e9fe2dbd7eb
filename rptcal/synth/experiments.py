"""The tests of the synthetic reference rig, simulated: friction staircases, coast-downs, DTC map.

Every test is a closed-loop simulation of one or two drivetrains with the true physics of
:mod:`rptcal.synth.rig_model`, advanced with :func:`rptcal.integrator.rk4_step` at a sub-step of
``dt/substeps`` (0.25 ms by default) and sampled at the 1 kHz of the acquisition; the samples are then
measured as described in :mod:`rptcal.synth.measurement`.

The drivetrain model
--------------------
A drivetrain is two rigid parts joined by the torque sensor: part A (the induction machine of the
emulator setup, or, in the hydraulic setup, the driving machine's air gap, massless and frictionless)
and part B (the AF-PMSM of the emulator setup, or the whole runner drivetrain of the hydraulic setup,
``J_a`` and ``τ_fa``). Each part may carry an actuator torque, positive when it drives::

    (J_A + J_B)·dω/dt = τ_A + τ_B − τ_f,A(ω) − τ_f,B(ω) − τ_cog,B(θ)        (eq. 7/8 with τ_h = 0)
    dτ_A/dt = (τ_A* − τ_A)/T_A,   dτ_B/dt = (τ_B* − τ_B)/T_B,   dθ/dt = ω

with ``sign(ω)`` of the friction replaced by ``tanh(ω/0.05 rad/s)`` so that a coast-down comes to
rest at ω = 0. Actuator A of the emulator setup is the IM under DTC: its target is the steady
air-gap torque ``τ̂ + e(τ̂, ω)`` while the drive modulates and 0 once it is switched off; the
AF-PMSM drives (actuator B, and actuator A of the hydraulic setup) follow their reference with the
current-loop lag. The sensor transmits ``τ_s = τ_A − τ_f,A(ω) − J_A·dω/dt`` from A to B.

Speed control is a discrete PI controller at 1 kHz (``K_p = 2·ω_n·J``, ``K_i = ω_n²·J``, i.e. two
real poles at ``−ω_n``), with the drive's own speed estimate (true speed plus 0.01 rad/s white
noise) as feedback and clamping anti-windup at the torque limit.

The tests
---------
* ``friction_*``: staircases of speed plateaus ``k·5.24`` rad/s held by the speed-controlled
  machine, with cosine ramps between them (the inertia spikes ``J·dω/dt`` of the characterised part).
  Hydraulic: the AF-PMSM drives each runner drivetrain, up and back down; the logged torque is the
  drive torque ``τ_fa + J_a·dω/dt``. Emulator ``im``: the AF-PMSM drives, the IM drive is off; the
  sensor reads ``τ_f,IM + J_IM·dω/dt``, logged with the sign that makes it the IM friction
  (positive for ω > 0); the staircase goes up, then through zero to the same negative speeds.
  Emulator ``pmsm``: the IM (DTC, speed-controlled) drives and the sensor reads
  ``τ_f,PMSM + τ_cog + J_PMSM·dω/dt``; the staircase goes up and back down.
* ``coastdown_*``: each drivetrain is held at its start speed, then its drive is switched off at
  its T0 (runner 2 a little after runner 1): ``tau_set`` drops to 0, the drive torque decays with
  its lag and the drivetrain decelerates on its friction alone, to standstill (hydraulic) or to
  about 20 rad/s (emulator), where the log ends.
* ``dtc_map``: at each speed of a grid the AF-PMSM holds the speed and the IM drive receives a
  staircase of setpoints ``tau_set``; the sensor reads ``τ_A − τ_f,IM − J_IM·dω/dt``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rptcal.errors import ComputationError
from rptcal.integrator import rk4_step
from rptcal.synth.measurement import (
    MeasurementModel,
    draw_gap,
    draw_outliers,
    encoder_counts,
    encoder_speed,
    sample_times,
    torque_sensor,
)
from rptcal.synth.rig_model import (
    Cogging,
    DtcDrive,
    EmulatorDrivetrain,
    HydraulicDrivetrain,
    MachineFriction,
    ReferenceRig,
)

__all__ = [
    "ExperimentPlan",
    "Program",
    "DrivetrainRun",
    "SimulationResult",
    "LogSpec",
    "MeasuredLog",
    "simulate",
    "plan_logs",
    "measure_log",
    "run_experiments",
    "LOG_FILES",
    "TORQUESTEP_FILES",
    "RELEASE_STYLES",
    "torquestep_logs",
]

#: The time-series logs written by ``rptcal synth``, in the order they are simulated.
LOG_FILES = (
    "friction_hydraulic.parquet",
    "friction_emulator_im.parquet",
    "friction_emulator_pmsm.parquet",
    "coastdown_hydraulic_1.parquet",
    "coastdown_hydraulic_2.parquet",
    "coastdown_hydraulic_3.parquet",
    "coastdown_emulator_1.parquet",
    "coastdown_emulator_2.parquet",
    "coastdown_emulator_3.parquet",
    "dtc_map.parquet",
)

#: The torque-step acceleration tests (the second inertia method), simulated apart from the
#: logs of :data:`LOG_FILES` so that those stay what they were before the tests existed.
TORQUESTEP_FILES = ("torquestep_hydraulic.parquet", "torquestep_emulator.parquet")

#: How a coast-down's drive lets go (:class:`ExperimentPlan` ``release_styles``).
RELEASE_STYLES = ("drop", "ramp", "zero")

ProgressFn = Callable[[int, int], None]


# --------------------------------------------------------------------------------------------
# the plan of the tests
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ExperimentPlan:
    """What the test engineer does: speeds, setpoints, durations and controller tuning.

    Parameters
    ----------
    speed_step : float
        Plateau spacing of the friction staircases (§4.1) [rad/s].
    n_steps : int
        Plateaus per direction; the top plateau is ``n_steps·speed_step`` [-].
    plateau_hold : float
        Duration of each plateau [s].
    step_ramp : float
        Duration of the cosine ramp between neighbouring plateaus [s].
    max_accel : float
        Peak acceleration of any commanded ramp (longer ramps for larger changes) [rad/s²].
    edge_hold : float
        Standstill at the start and the end of a staircase [s].
    staircase_bandwidth : float
        ω_n of the speed controllers during the staircases and the coast-down holds [rad/s].
    dtc_bandwidth : float
        ω_n of the AF-PMSM speed controller that holds the speed of the DTC map [rad/s].
    feedback_noise : float
        Std of the drives' own speed estimate used by the speed controllers [rad/s].
    torque_limit : float
        Clamp of every speed controller's output (the 37 kW IM's torque at 1500 rpm) [N·m].
    hydraulic_starts, emulator_starts : tuple of (float, float)
        Start speed of runner 1 and runner 2 for each of the coast-down tests [rad/s].
    coastdown_hold : float
        Steady speed before runner 1's T0 [s].
    coastdown_stagger : float
        Runner 2's T0 is this much later than runner 1's [s].
    hydraulic_rest : float
        Logged standstill after the slower runner has stopped [s].
    emulator_end_speed : float
        An emulator coast-down log ends when both runners are below this speed [rad/s].
    dtc_speeds : tuple of float
        Speed grid of the DTC map [rad/s].
    dtc_setpoints : tuple of float
        Setpoint staircase at each speed, in order [N·m].
    dtc_hold : float
        Duration of each setpoint [s].
    dtc_speed_ramp : float
        Duration of the speed change between grid speeds [s].
    dtc_settle : float
        Hold at zero setpoint after each speed change [s].
    dtc_setpoint_ramp : float
        Linear ramp from 0 to the first setpoint and from the last one back to 0 [s].
    substeps : int
        RK4 sub-steps per 1 ms sample [-].
    coastdown_accel : float
        Peak acceleration of the speed-controlled ramp from standstill to the start speed of a
        coast-down; 0: the log starts at the start speed (the default) [rad/s²].
    coastdown_holds : tuple of (float, float)
        Per coast-down test, the hold at the start speed of runner 1 and runner 2 before its
        release (after the ramp, if any); empty: ``coastdown_hold`` and ``coastdown_hold +
        coastdown_stagger`` [s].
    release_styles : tuple of (str, str)
        Per coast-down test and runner, how the drive lets go: ``"drop"`` (the setpoint steps to
        0; in the emulator setup the IM drive is switched off with it), ``"ramp"`` (the setpoint
        ramps linearly to 0 over ``release_ramp``, then the drive is switched off) or
        ``"zero"`` (emulator: the IM drive is commanded 0 N·m but keeps modulating, so its
        torque error acts during the coast-down); empty: ``"drop"`` everywhere.
    release_ramp : float
        Duration of a ``"ramp"`` release [s].
    stribeck : (float, float)
        Stribeck term of every machine's friction, relative amplitude and width
        (:class:`DrivetrainRun`); (0, ·): none [-], [rad/s].
    friction_drift : float
        Relative change of every friction torque over each log, linear in time and centred on
        the log's middle (a machine warming up: < 0) [-].
    torquestep_speeds : tuple of float
        Speeds of the torque-step tests [rad/s].
    torquestep_delta : float
        Torque step ±Δ about the holding torque [N·m].
    torquestep_period : float
        Period of the ±Δ square wave of the torque-step tests [s].
    torquestep_cycles : int
        Square-wave periods at each speed [-].
    torquestep_hold : float
        Speed-controlled hold before and open-loop hold at the holding torque after the square
        wave, at each speed [s].
    edge_drive_off : bool
        The driving machine's speed control is off during the standstill at the start and the
        end of a staircase (a zero reference of the torque sensor: no holding torque); False:
        it holds zero speed there (the default) [-].
    """

    speed_step: float = 5.24
    n_steps: int = 30
    plateau_hold: float = 2.5
    step_ramp: float = 0.3
    max_accel: float = 30.0
    edge_hold: float = 1.0
    staircase_bandwidth: float = 12.0
    dtc_bandwidth: float = 25.0
    feedback_noise: float = 0.01
    torque_limit: float = 235.0
    hydraulic_starts: tuple[tuple[float, float], ...] = ((157.0, 152.0), (150.0, 145.0),
                                                         (143.0, 156.0))
    emulator_starts: tuple[tuple[float, float], ...] = ((156.0, 151.0), (148.0, 143.0),
                                                        (141.0, 155.0))
    coastdown_hold: float = 3.0
    coastdown_stagger: float = 0.5
    hydraulic_rest: float = 2.0
    emulator_end_speed: float = 20.0
    dtc_speeds: tuple[float, ...] = tuple(float(w) for w in range(10, 151, 10))
    dtc_setpoints: tuple[float, ...] = tuple(float(v) for v in range(-200, 201, 25))
    dtc_hold: float = 0.8
    dtc_speed_ramp: float = 1.0
    dtc_settle: float = 1.0
    dtc_setpoint_ramp: float = 0.5
    substeps: int = 4
    coastdown_accel: float = 0.0
    coastdown_holds: tuple[tuple[float, float], ...] = ()
    release_styles: tuple[tuple[str, str], ...] = ()
    release_ramp: float = 0.5
    stribeck: tuple[float, float] = (0.0, 1.0)
    friction_drift: float = 0.0
    torquestep_speeds: tuple[float, ...] = (40.0, 80.0, 120.0)
    torquestep_delta: float = 10.0
    torquestep_period: float = 1.2
    torquestep_cycles: int = 2
    torquestep_hold: float = 1.0
    edge_drive_off: bool = False

    def __post_init__(self) -> None:
        if len(self.hydraulic_starts) != 3 or len(self.emulator_starts) != 3:
            raise ComputationError("ExperimentPlan: three coast-down tests per setup")
        if self.n_steps < 1 or self.substeps < 1:
            raise ComputationError("ExperimentPlan: 'n_steps' and 'substeps' must be >= 1")
        for name in ("coastdown_holds", "release_styles"):
            if getattr(self, name) and len(getattr(self, name)) != 3:
                raise ComputationError(f"ExperimentPlan: '{name}': one pair per coast-down test")
        for pair in self.release_styles:
            for style in pair:
                if style not in RELEASE_STYLES:
                    raise ComputationError(f"ExperimentPlan: release style {style!r}: expected "
                                           f"one of {', '.join(RELEASE_STYLES)}")

    @classmethod
    def quick(cls) -> ExperimentPlan:
        """A much shorter plan with the same structure (for tests of the generator itself)."""
        return cls(n_steps=3, plateau_hold=2.0, hydraulic_starts=((40.0, 36.0), (34.0, 38.0),
                                                                   (30.0, 32.0)),
                   emulator_starts=((50.0, 46.0), (46.0, 49.0), (48.0, 45.0)),
                   coastdown_hold=2.0, hydraulic_rest=1.0, emulator_end_speed=28.0,
                   dtc_speeds=(20.0, 90.0),
                   dtc_setpoints=(-200.0, -100.0, 0.0, 100.0, 200.0),
                   torquestep_speeds=(40.0,), torquestep_cycles=1)

    def plateau_levels(self) -> np.ndarray:
        """The positive plateau speeds ``k·speed_step``, k = 1..n_steps [rad/s]."""
        return self.speed_step * np.arange(1, self.n_steps + 1)

    def to_dict(self) -> dict:
        """The plan as plain JSON values."""
        def plain(v):
            if isinstance(v, tuple):
                return [plain(x) for x in v]
            if isinstance(v, str):
                return v
            return int(v) if isinstance(v, int) else float(v)
        return {name: plain(getattr(self, name)) for name in self.__dataclass_fields__}


# --------------------------------------------------------------------------------------------
# reference programs (speed and setpoint profiles)
# --------------------------------------------------------------------------------------------

class Program:
    """A multi-channel command profile built from holds, ramps and steps.

    Parameters
    ----------
    **initial : float
        Channel names and their initial values.

    Examples
    --------
    >>> p = Program(omega=0.0)
    >>> p.hold(1.0); p.move(0.5, omega=5.24); p.hold(2.0)
    >>> float(p.sample(4000, 1e-3)["omega"][-1])
    5.24
    """

    def __init__(self, **initial: float) -> None:
        self.t = 0.0
        self.values = {k: float(v) for k, v in initial.items()}
        self._segments: dict[str, list[tuple[float, float, float, float, str]]] = {
            k: [] for k in initial}

    def hold(self, duration: float) -> None:
        """Keep every channel constant for ``duration`` [s]."""
        self.move(duration)

    def set(self, **values: float) -> None:
        """Step channels to new values at the current time."""
        for k, v in values.items():
            self.values[k] = float(v)

    def move(self, duration: float, shape: str = "cosine", **targets: float) -> None:
        """Ramp the named channels to their targets over ``duration`` [s]; the others hold.

        Parameters
        ----------
        duration : float
            Ramp duration [s].
        shape : {"cosine", "linear"}
            Cosine ramps start and end with zero slope.
        **targets : float
            Channel → value at the end of the ramp.
        """
        t1 = self.t + float(duration)
        for k, v0 in self.values.items():
            v1 = float(targets.get(k, v0))
            self._segments[k].append((self.t, t1, v0, v1, shape))
            self.values[k] = v1
        self.t = t1

    def sample(self, n: int, dt: float) -> dict[str, np.ndarray]:
        """Evaluate every channel at ``t = k·dt``, k = 0..n−1 (the final value after the end).

        Parameters
        ----------
        n : int
            Number of samples [-].
        dt : float
            Sample period [s].

        Returns
        -------
        dict of str to numpy.ndarray
        """
        t = np.arange(n) * dt
        out = {}
        for k, segments in self._segments.items():
            y = np.full(n, self.values[k])
            for t0, t1, v0, v1, shape in segments:
                i0 = int(math.ceil(t0 / dt - 1e-9))
                i1 = min(int(math.ceil(t1 / dt - 1e-9)), n)
                if i1 <= i0:
                    continue
                x = (t[i0:i1] - t0) / (t1 - t0)
                if shape == "cosine":
                    x = 0.5 * (1.0 - np.cos(np.pi * x))
                y[i0:i1] = v0 + (v1 - v0) * x
            out[k] = y
        return out


def _ramp_time(plan: ExperimentPlan, delta: float) -> float:
    """Cosine ramp duration: at least ``step_ramp``, peak acceleration at most ``max_accel``."""
    return max(plan.step_ramp, 0.5 * math.pi * abs(delta) / plan.max_accel)


def _staircase(plan: ExperimentPlan, levels: np.ndarray) -> tuple[Program, list[dict]]:
    """Speed staircase through ``levels`` from and back to standstill; the plateau windows."""
    p = Program(omega=0.0)
    p.hold(plan.edge_hold)
    plateaus = []
    for level in levels:
        p.move(_ramp_time(plan, level - p.values["omega"]), omega=float(level))
        t0 = p.t
        p.hold(plan.plateau_hold)
        plateaus.append({"omega": float(level), "t_start": round(t0, 9), "t_end": round(p.t, 9)})
    p.move(_ramp_time(plan, p.values["omega"]), omega=0.0)
    p.hold(plan.edge_hold)
    return p, plateaus


# --------------------------------------------------------------------------------------------
# the drivetrain simulation
# --------------------------------------------------------------------------------------------

_NO_FRICTION = MachineFriction(0.0, 0.0, 0.0)


@dataclass
class DrivetrainRun:
    """One drivetrain in one test: its physics and its control program (module docstring).

    Parameters
    ----------
    inertia_a, inertia_b : float
        Inertia of part A and part B [kg·m²].
    friction_a, friction_b : MachineFriction
        Friction of each part.
    cogging_b : Cogging
        Cogging torque of part B.
    lag_a, lag_b : float
        Actuator time constants [s].
    dtc : DtcDrive or None
        Actuator A is this DTC drive (else a current-controlled drive with lag ``lag_a``).
    pi_actuator : {"a", "b"}
        The actuator the speed controller drives.
    bandwidth : float
        ω_n of the speed controller [rad/s].
    omega_ref : numpy.ndarray
        Speed reference per sample [rad/s].
    pi_on : numpy.ndarray of bool
        Speed control active per sample.
    setpoint_a : numpy.ndarray
        Command of actuator A per sample when the speed controller does not drive it [N·m].
    enable_a : numpy.ndarray of bool
        The DTC drive modulates (else its torque decays to 0).
    omega0, torque_a0, torque_b0, integrator0 : float
        Initial speed [rad/s], actuator torques and controller integrator [N·m].
    setpoint_b : numpy.ndarray or None
        Command of actuator B per sample when the speed controller does not drive it (None: 0,
        an idle AF-PMSM) [N·m].
    stribeck : (float, float)
        Stribeck term of both parts' friction: relative amplitude ``s`` and width ``ω_s``; each
        part's Coulomb term becomes ``β·(1 + s·exp(−(ω/ω_s)²))·sign(ω)`` [-], [rad/s].
    drift : float
        Slow (temperature) drift of both parts' friction: the whole friction torque is scaled
        by ``1 + drift·(t − drift_t0)`` [1/s].
    drift_t0 : float
        Time at which the drift scale is 1 (the middle of the log: the log's mean friction is
        the nominal one) [s].
    """

    inertia_a: float
    inertia_b: float
    friction_a: MachineFriction
    friction_b: MachineFriction
    cogging_b: Cogging
    lag_a: float
    lag_b: float
    dtc: DtcDrive | None
    pi_actuator: str
    bandwidth: float
    omega_ref: np.ndarray
    pi_on: np.ndarray
    setpoint_a: np.ndarray
    enable_a: np.ndarray
    omega0: float = 0.0
    torque_a0: float = 0.0
    torque_b0: float = 0.0
    integrator0: float = 0.0
    setpoint_b: np.ndarray | None = None
    stribeck: tuple[float, float] = (0.0, 1.0)
    drift: float = 0.0
    drift_t0: float = 0.0

    def part_friction(self, part: str, omega: np.ndarray, t: np.ndarray | float | None,
                      stop_width: float) -> np.ndarray:
        """True friction torque of part ``"a"`` or ``"b"`` with the Stribeck term and the drift.

        Parameters
        ----------
        part : {"a", "b"}
            The part.
        omega : array_like
            Speed [rad/s].
        t : array_like, float or None
            Time (for the drift; None: no drift) [s].
        stop_width : float
            Smooth sign width of the simulation [rad/s].

        Returns
        -------
        numpy.ndarray
            Friction torque, positive when braking a positive speed [N·m].
        """
        fr = self.friction_a if part == "a" else self.friction_b
        w = np.asarray(omega, dtype=float)
        tau = fr.torque(w, stop_width)
        amp, width = self.stribeck
        if amp:
            tau = tau + fr.beta * amp * np.exp(-(w / width) ** 2) * np.tanh(w / stop_width)
        if self.drift and t is not None:
            tau = tau * (1.0 + self.drift * (np.asarray(t, dtype=float) - self.drift_t0))
        return tau

    @property
    def inertia(self) -> float:
        """Total inertia [kg·m²]."""
        return float(self.inertia_a + self.inertia_b)

    @property
    def friction(self) -> MachineFriction:
        """Total friction."""
        return self.friction_a + self.friction_b

    @property
    def n_samples(self) -> int:
        """Samples of the program [-]."""
        return int(self.omega_ref.size)


def hydraulic_run(tr: HydraulicDrivetrain, rig: ReferenceRig, n: int, **program) -> DrivetrainRun:
    """A hydraulic-setup drivetrain driven by its AF-PMSM (actuator A, massless air gap)."""
    return DrivetrainRun(inertia_a=0.0, inertia_b=tr.inertia, friction_a=_NO_FRICTION,
                         friction_b=tr.friction, cogging_b=Cogging(), lag_a=rig.pmsm_torque_lag,
                         lag_b=rig.pmsm_torque_lag, dtc=None, **_program(n, **program))


def emulator_run(tr: EmulatorDrivetrain, rig: ReferenceRig, n: int, **program) -> DrivetrainRun:
    """An emulator-setup drivetrain: IM under DTC (A), sensor, AF-PMSM with cogging (B)."""
    return DrivetrainRun(inertia_a=tr.inertia_im, inertia_b=tr.inertia_pmsm,
                         friction_a=tr.friction_im, friction_b=tr.friction_pmsm,
                         cogging_b=tr.cogging, lag_a=tr.drive.lag, lag_b=rig.pmsm_torque_lag,
                         dtc=tr.drive, **_program(n, **program))


def _program(n: int, *, pi_actuator: str, bandwidth: float, omega_ref, pi_on=True,
             setpoint_a=0.0, enable_a=True, omega0: float = 0.0, torque_a0: float = 0.0,
             torque_b0: float = 0.0, integrator0: float = 0.0, setpoint_b=0.0,
             stribeck: tuple[float, float] = (0.0, 1.0), drift: float = 0.0,
             drift_t0: float = 0.0) -> dict:
    def arr(v, dtype):
        a = np.asarray(v, dtype=dtype)
        return np.full(n, a, dtype=dtype) if a.ndim == 0 else a[:n].copy()
    return {"pi_actuator": pi_actuator, "bandwidth": float(bandwidth),
            "omega_ref": arr(omega_ref, float), "pi_on": arr(pi_on, bool),
            "setpoint_a": arr(setpoint_a, float), "enable_a": arr(enable_a, bool),
            "omega0": float(omega0), "torque_a0": float(torque_a0),
            "torque_b0": float(torque_b0), "integrator0": float(integrator0),
            "setpoint_b": arr(setpoint_b, float),
            "stribeck": (float(stribeck[0]), float(stribeck[1])), "drift": float(drift),
            "drift_t0": float(drift_t0)}


@dataclass
class SimulationResult:
    """True signals at the nominal sample instants ``k·dt``, one column per drivetrain run.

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


def simulate(runs: list[DrivetrainRun], *, dt: float, substeps: int, stop_width: float,
             torque_limit: float, feedback_noise: float, rng: np.random.Generator,
             progress: ProgressFn | None = None) -> SimulationResult:
    """Simulate drivetrains side by side (one state vector, one RK4 loop) with their PI loops.

    Runs shorter than the longest keep their last command until the end; their extra samples
    are simply not logged.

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
        Random source of the feedback noise.
    progress : callable, optional
        ``progress(done, total)`` after each simulated second.

    Returns
    -------
    SimulationResult
    """
    n = len(runs)
    n_samples = max(r.n_samples for r in runs)

    def col(attr):
        return np.array([float(getattr(r, attr)) for r in runs])

    def program(attr, dtype):
        out = np.empty((n_samples, n), dtype=dtype)
        for j, r in enumerate(runs):
            a = getattr(r, attr)
            out[: a.size, j] = a
            out[a.size:, j] = a[-1]
        return out

    inertia = col("inertia")
    inertia_inv = 1.0 / inertia
    fric = [r.friction for r in runs]
    alpha = np.array([f.alpha for f in fric])
    beta = np.array([f.beta for f in fric])
    gamma = np.array([f.gamma for f in fric])
    s_amp = np.array([r.stribeck[0] for r in runs]) * beta
    s_inv = 1.0 / np.array([r.stribeck[1] for r in runs])
    drift = col("drift")
    drift_t0 = col("drift_t0")
    with_stribeck, with_drift = bool(np.any(s_amp)), bool(np.any(drift))
    cog_amp = np.array([r.cogging_b.amplitude for r in runs])
    cog_n = np.array([r.cogging_b.periods_per_rev for r in runs])
    cog_phase = np.array([r.cogging_b.phase for r in runs])
    inv_lag_a = 1.0 / col("lag_a")
    inv_lag_b = 1.0 / col("lag_b")
    inv_width = 1.0 / stop_width
    is_dtc = np.array([r.dtc is not None for r in runs])
    drives = DtcDrive.stack([r.dtc if r.dtc is not None else DtcDrive() for r in runs])
    pi_a = np.array([r.pi_actuator == "a" for r in runs])
    pi_b = ~pi_a
    bw = col("bandwidth")
    kp = 2.0 * bw * inertia
    ki = bw * bw * inertia

    omega_ref = program("omega_ref", float)
    pi_on = program("pi_on", bool)
    setpoint_a = program("setpoint_a", float)
    enable_a = program("enable_a", bool)
    setpoint_b = np.zeros((n_samples, n))
    for j, r in enumerate(runs):
        if r.setpoint_b is not None:
            setpoint_b[: r.setpoint_b.size, j] = r.setpoint_b
            setpoint_b[r.setpoint_b.size:, j] = r.setpoint_b[-1]

    theta_rec = np.empty((n_samples, n))
    omega_rec = np.empty((n_samples, n))
    ta_rec = np.empty((n_samples, n))
    tb_rec = np.empty((n_samples, n))
    cmd_rec = np.empty((n_samples, n))
    cmd_b_rec = np.empty((n_samples, n))

    x = np.concatenate([np.zeros(n), col("omega0"), col("torque_a0"), col("torque_b0")])
    integ = col("integrator0")
    target = np.zeros(2 * n)
    h = dt / substeps

    def f(_t: float, s: np.ndarray) -> np.ndarray:
        w = s[n:2 * n]
        sgn = np.tanh(w * inv_width)
        fr = w * (alpha + gamma * np.abs(w)) + beta * sgn
        if with_stribeck:
            fr = fr + s_amp * np.exp(-(w * s_inv) ** 2) * sgn
        if with_drift:
            fr = fr * (1.0 + drift * (_t - drift_t0))
        cog = cog_amp * np.sin(cog_n * s[:n] + cog_phase)
        dw = (s[2 * n:3 * n] + s[3 * n:] - fr - cog) * inertia_inv
        dtau = (target - s[2 * n:]) * inv_lag
        return np.concatenate([w, dw, dtau])

    inv_lag = np.concatenate([inv_lag_a, inv_lag_b])
    chunk = max(1, int(round(1.0 / dt)))
    total = n_samples
    for c0 in range(0, n_samples, chunk):
        c1 = min(c0 + chunk, n_samples)
        noise = rng.normal(0.0, feedback_noise, (c1 - c0, n))
        for k in range(c0, c1):
            w = x[n:2 * n]
            theta_rec[k] = x[:n]
            omega_rec[k] = w
            ta_rec[k] = x[2 * n:3 * n]
            tb_rec[k] = x[3 * n:]
            # discrete PI speed control with clamping anti-windup
            on = pi_on[k]
            err = omega_ref[k] - (w + noise[k - c0])
            raw = kp * err + integ
            u = np.clip(raw, -torque_limit, torque_limit)
            windup = ((raw > torque_limit) & (err > 0)) | ((raw < -torque_limit) & (err < 0))
            integ = np.where(on & ~windup, integ + ki * err * dt, integ)
            u = np.where(on, u, 0.0)
            cmd_a = np.where(pi_a & on, u, setpoint_a[k])
            cmd_b = np.where(pi_b & on, u, setpoint_b[k])
            cmd_rec[k] = cmd_a
            cmd_b_rec[k] = cmd_b
            tgt_a = np.where(is_dtc, np.where(enable_a[k], drives.airgap_torque(cmd_a, w), 0.0),
                             cmd_a)
            target[:n] = tgt_a
            target[n:] = cmd_b
            t = k * dt
            for i in range(substeps):
                x = rk4_step(f, t + i * h, x, h)
        if not np.all(np.isfinite(x)):
            raise ComputationError("synthetic rig simulation diverged (non-finite state)")
        if progress is not None:
            progress(c1, total)
    return SimulationResult(dt=dt, theta=theta_rec, omega=omega_rec, torque_a=ta_rec,
                            torque_b=tb_rec, command_a=cmd_rec, command_b=cmd_b_rec)


def sensor_torque(run: DrivetrainRun, theta: np.ndarray, omega: np.ndarray, torque_a: np.ndarray,
                  torque_b: np.ndarray, stop_width: float, t: np.ndarray | None = None
                  ) -> np.ndarray:
    """True torque transmitted by the sensor from part A to part B, ``τ_A − τ_f,A − J_A·dω/dt``.

    Parameters
    ----------
    run : DrivetrainRun
        The drivetrain.
    theta, omega : numpy.ndarray
        Shaft angle [rad] and speed [rad/s].
    torque_a, torque_b : numpy.ndarray
        Actuator torques [N·m].
    stop_width : float
        Smooth sign width of the simulation [rad/s].
    t : numpy.ndarray or None
        Sample times, for the friction drift of :class:`DrivetrainRun` [s].

    Returns
    -------
    numpy.ndarray
        Sensor torque [N·m].
    """
    fa = run.part_friction("a", omega, t, stop_width)
    total = fa + run.part_friction("b", omega, t, stop_width) + run.cogging_b.torque(theta)
    domega = (torque_a + torque_b - total) / run.inertia
    return torque_a - fa - run.inertia_a * domega


# --------------------------------------------------------------------------------------------
# the logs
# --------------------------------------------------------------------------------------------

@dataclass
class LogSpec:
    """One log to simulate: its drivetrains, how its channels are formed and its ground truth.

    Attributes
    ----------
    name : str
        File name.
    setup : str
        ``hydraulic`` or ``emulator`` (whose torque sensors measure).
    runs : list of DrivetrainRun
        Runner 1 and runner 2.
    n_rows : int
        Logged rows (the simulation has one more sample: the encoder's reference).
    torque_sign : float
        +1, or −1 where the logged torque is the friction of part A driven from part B.
    with_setpoints : bool
        Log ``tau_set1``, ``tau_set2``.
    info : dict
        The log's entry in ``truth.json["logs"]``.
    keep_out : list of (float, float)
        Windows a gap must not touch [s].
    end_speed : float or None
        Truncate the log once every runner is below this speed (+0.1 s) [rad/s].
    setpoint_of : {"a", "b"}
        The actuator whose command is logged as ``tau_set``.
    """

    name: str
    setup: str
    runs: list[DrivetrainRun]
    n_rows: int
    torque_sign: float = 1.0
    with_setpoints: bool = False
    info: dict = field(default_factory=dict)
    keep_out: list[tuple[float, float]] = field(default_factory=list)
    end_speed: float | None = None
    setpoint_of: str = "a"


def _samples(duration: float, dt: float) -> int:
    return int(math.ceil(duration / dt - 1e-9)) + 1


def _friction_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    levels = plan.plateau_levels()
    up_down = np.concatenate([levels, levels[-2::-1]])
    both_signs = np.concatenate([levels, -levels])
    logs = []
    for name, setup, component, lv in (
            ("friction_hydraulic.parquet", "hydraulic", "drivetrain", up_down),
            ("friction_emulator_im.parquet", "emulator", "im", both_signs),
            ("friction_emulator_pmsm.parquet", "emulator", "pmsm", up_down)):
        prog, plateaus = _staircase(plan, lv)
        n = _samples(prog.t, dt) + 1
        ref = prog.sample(n, dt)["omega"]
        tk = np.arange(n) * dt
        pi_on = (~((tk < plan.edge_hold - 1e-9) | (tk > prog.t - plan.edge_hold + 1e-9))
                 if plan.edge_drive_off else True)
        extras = _extras(plan, n, dt)
        runs = []
        for i in range(2):
            if setup == "hydraulic":
                runs.append(hydraulic_run(rig.hydraulic[i], rig, n, pi_actuator="a",
                                          bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                          pi_on=pi_on, **extras))
            else:
                drives_pmsm = component == "im"
                runs.append(emulator_run(rig.emulator[i], rig, n,
                                         pi_actuator="b" if drives_pmsm else "a",
                                         bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                         enable_a=not drives_pmsm, pi_on=pi_on, **extras))
        driving = {"hydraulic": "pmsm", "im": "pmsm", "pmsm": "im"}[
            "hydraulic" if setup == "hydraulic" else component]
        info = {
            "kind": "friction", "setup": setup, "component": component,
            "runners": ["runner1", "runner2"], "driving_machine": driving,
            "plateau_speeds": [p["omega"] for p in plateaus], "plateaus": plateaus,
            "measures": {"hydraulic": "tau_fa(omega) + J_a*domega/dt (whole drivetrain)",
                         "im": "tau_f_im(omega) + J_im*domega/dt (sign: IM friction > 0 "
                               "for omega > 0)",
                         "pmsm": "tau_f_pmsm(omega) + cogging + J_pmsm*domega/dt"}[
                "hydraulic" if setup == "hydraulic" else component],
        }
        logs.append(LogSpec(name=name, setup=setup, runs=runs, n_rows=n - 1,
                            torque_sign=-1.0 if component == "im" else 1.0, info=info))
    return logs


def _coastdown_time(friction: MachineFriction, inertia: float, w0: float, w1: float) -> float:
    """Upper bound of the time to decelerate from w0 to w1 > 0 (γ ≥ 0 only shortens it) [s]."""
    a, b = friction.alpha, friction.beta
    if a <= 0.0:
        return inertia * (w0 - w1) / b
    return inertia / a * math.log((w0 + b / a) / (w1 + b / a))


def _extras(plan: ExperimentPlan, n: int, dt: float) -> dict:
    """The Stribeck term and the friction drift of the runs of a log of ``n`` samples."""
    out: dict = {}
    if plan.stribeck[0]:
        out["stribeck"] = plan.stribeck
    if plan.friction_drift:
        duration = (n - 1) * dt
        out["drift"] = plan.friction_drift / duration
        out["drift_t0"] = 0.5 * duration
    return out


def _coastdown_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    logs = []
    for setup, starts in (("hydraulic", plan.hydraulic_starts),
                          ("emulator", plan.emulator_starts)):
        for test, speeds in enumerate(starts, start=1):
            holds = (plan.coastdown_holds[test - 1] if plan.coastdown_holds else
                     tuple(plan.coastdown_hold + i * plan.coastdown_stagger for i in range(2)))
            styles = plan.release_styles[test - 1] if plan.release_styles else ("drop", "drop")
            ramps = [0.5 * math.pi * w / plan.coastdown_accel if plan.coastdown_accel > 0.0
                     else 0.0 for w in speeds]
            lead = plan.edge_hold if plan.coastdown_accel > 0.0 else 0.0
            # t_rel: the release starts; t0: the free deceleration starts (truth T0)
            t_rel = [lead + ramp + hold for ramp, hold in zip(ramps, holds, strict=True)]
            t0s = [tr + (plan.release_ramp if st == "ramp" else 0.0)
                   for tr, st in zip(t_rel, styles, strict=True)]
            trains = rig.hydraulic if setup == "hydraulic" else rig.emulator
            if setup == "hydraulic":
                stops = [t0 + _coastdown_time(tr.friction, tr.inertia, w, 0.0)
                         for t0, tr, w in zip(t0s, trains, speeds, strict=True)]
                duration = max(stops) + plan.hydraulic_rest
            else:
                stops = [t0 + _coastdown_time(tr.friction, tr.inertia, w, plan.emulator_end_speed)
                         for t0, tr, w in zip(t0s, trains, speeds, strict=True)]
                # a drive left on ("zero") slows the deceleration by its torque error
                duration = max(stops) * (1.5 if "zero" in styles else 1.05) + 1.0
            n = _samples(duration, dt) + 1
            t = np.arange(n) * dt
            extras = _extras(plan, n, dt)
            runs = []
            for tr, w0, t_r, t0, ramp, style in zip(trains, speeds, t_rel, t0s, ramps, styles,
                                                    strict=True):
                held = t < t_r - 1e-9
                f0 = float(tr.friction.torque(w0))
                start = {"omega_ref": w0, "omega0": w0, "torque_a0": f0}
                if ramp > 0.0:
                    p = Program(omega=0.0)
                    p.hold(lead)
                    p.move(ramp, omega=w0)
                    start = {"omega_ref": p.sample(n, dt)["omega"], "omega0": 0.0,
                             "torque_a0": 0.0}
                hold_torque = f0 if setup == "hydraulic" else float(tr.drive.setpoint_for(f0, w0))
                setpoint = 0.0
                if style == "ramp":
                    setpoint = hold_torque * np.clip((t0 - t) / plan.release_ramp, 0.0, 1.0)
                    setpoint = np.where(held, 0.0, setpoint)
                integ = 0.0 if ramp > 0.0 else hold_torque
                if setup == "hydraulic":
                    runs.append(hydraulic_run(tr, rig, n, pi_actuator="a",
                                              bandwidth=plan.staircase_bandwidth, pi_on=held,
                                              integrator0=integ, setpoint_a=setpoint,
                                              **start, **extras))
                else:
                    enable = (True if style == "zero" else
                              t < t0 - 1e-9 if style == "ramp" else held)
                    runs.append(emulator_run(tr, rig, n, pi_actuator="a",
                                             bandwidth=plan.staircase_bandwidth, pi_on=held,
                                             enable_a=enable, integrator0=integ,
                                             setpoint_a=setpoint, **start, **extras))
            info = {
                "kind": "coastdown", "setup": setup, "test": test,
                "runners": ["runner1", "runner2"],
                "omega_start": {f"runner{i + 1}": float(w) for i, w in enumerate(speeds)},
                "T0": {f"runner{i + 1}": round(t0, 9) for i, t0 in enumerate(t0s)},
                "released": "tau_set drops to 0 at T0; the drive torque decays with its lag",
                "T_definition": "T: first sample after T0 at which the true speed is <= omega_T "
                                "(hydraulic: <= 0.01 rad/s, standstill)",
            }
            if plan.release_styles or plan.coastdown_holds or plan.coastdown_accel > 0.0:
                info["released"] = (
                    "per runner (release_style): drop: tau_set steps to 0 at T0 (emulator: the "
                    "IM drive is switched off with it); ramp: tau_set ramps linearly to 0 from "
                    "t_release to T0, then the drive is switched off; zero: the IM drive is "
                    "commanded 0 N·m at T0 and keeps modulating (its torque error acts)")
                info["release_style"] = {f"runner{i + 1}": st for i, st in enumerate(styles)}
                info["t_release"] = {f"runner{i + 1}": round(v, 9) for i, v in enumerate(t_rel)}
                info["hold"] = {f"runner{i + 1}": round(float(v), 9) for i, v in enumerate(holds)}
                if plan.coastdown_accel > 0.0:
                    info["ramp_accel"] = float(plan.coastdown_accel)
            if setup == "hydraulic":
                info["omega_T"] = 0.0
            else:
                info["omega_T"] = 35.0
                info["omega_end"] = float(plan.emulator_end_speed)
            keep = [(min(t_r, t0) - 1.0, t0 + 1.0) for t_r, t0 in zip(t_rel, t0s, strict=True)]
            logs.append(LogSpec(name=f"coastdown_{setup}_{test}.parquet", setup=setup, runs=runs,
                                n_rows=n - 1, with_setpoints=True, info=info, keep_out=keep,
                                end_speed=plan.emulator_end_speed if setup == "emulator"
                                else None))
    return logs


def torquestep_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """The torque-step acceleration tests of :data:`TORQUESTEP_FILES` (the second inertia method).

    At each speed of ``plan.torquestep_speeds`` the drive that holds the speed (hydraulic: the
    AF-PMSM of each runner drivetrain; emulator: the AF-PMSM, with the IM drive off) holds it
    for ``torquestep_hold``, then leaves speed control and commands a square wave of torque
    about the holding torque ``τ_f(ω)``: ``+Δ`` for half a period, ``∓Δ`` for whole periods,
    then the holding torque again for ``torquestep_hold`` (open loop), so that ``dω/dt``
    changes by ``±Δ/J`` or ``±2Δ/J`` at each step while the speed stays within
    ``±Δ·period/(2J)`` of the plateau; then speed control takes over and moves to the next
    speed. ``tau_setN`` is the command of the stepping drive (which follows it with its
    current-loop lag); ``tauN`` is the sensor: hydraulic, the drive torque on the runner
    drivetrain; emulator, the torque the idle IM transmits, ``−τ_f,IM − J_IM·dω/dt``.
    """
    p = Program(omega=0.0, tau=0.0, open=0.0)
    p.hold(plan.edge_hold)
    steps, segments = [], []
    half, delta = 0.5 * plan.torquestep_period, plan.torquestep_delta
    for w in plan.torquestep_speeds:
        p.move(_ramp_time(plan, w - p.values["omega"]), omega=float(w))
        p.hold(plan.torquestep_hold)
        t_open = p.t
        levels = [+1.0] + [(-1.0) ** k for k in range(1, 2 * plan.torquestep_cycles)] + [0.0]
        durations = [half] + [2 * half] * (2 * plan.torquestep_cycles - 1) + [
            plan.torquestep_hold]
        # the last square-wave level lasts half a period, so the speed returns to the plateau
        durations[-2] = half
        for level, dur in zip(levels, durations, strict=True):
            p.set(tau=level, open=1.0)
            steps.append({"omega": float(w), "t": round(p.t, 9), "level": level})
            p.hold(dur)
        p.set(tau=0.0, open=0.0)
        segments.append({"omega": float(w), "t_open": round(t_open, 9), "t_close": round(p.t, 9)})
    p.move(_ramp_time(plan, p.values["omega"]), omega=0.0)
    p.hold(plan.edge_hold)
    n = _samples(p.t, dt) + 1
    prog = p.sample(n, dt)
    opened = prog["open"] > 0.5
    ref = prog["omega"]
    extras = _extras(plan, n, dt)
    logs = []
    for setup in ("hydraulic", "emulator"):
        runs = []
        for i in range(2):
            if setup == "hydraulic":
                tr = rig.hydraulic[i]
                base = np.asarray(tr.friction.torque(ref), dtype=float)
                cmd = np.where(opened, base + delta * prog["tau"], 0.0)
                runs.append(hydraulic_run(tr, rig, n, pi_actuator="a",
                                          bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                          pi_on=~opened, setpoint_a=cmd, **extras))
            else:
                tr = rig.emulator[i]
                base = np.asarray(tr.friction.torque(ref), dtype=float)
                cmd = np.where(opened, base + delta * prog["tau"], 0.0)
                runs.append(emulator_run(tr, rig, n, pi_actuator="b",
                                         bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                         pi_on=~opened, setpoint_b=cmd, enable_a=False,
                                         **extras))
        trains = rig.hydraulic if setup == "hydraulic" else rig.emulator
        info = {"kind": "torque_steps", "setup": setup, "runners": ["runner1", "runner2"],
                "speeds": [float(w) for w in plan.torquestep_speeds], "delta": float(delta),
                "period": float(plan.torquestep_period), "steps": steps, "open_loop": segments,
                "J": {f"runner{i + 1}": float(tr.inertia) for i, tr in enumerate(trains)},
                "stepping_drive": "pmsm",
                "measures": ("tau_set: torque command of the AF-PMSM drive of each drivetrain "
                             "(holding torque tau_f(omega_plateau) +- delta while open loop); "
                             + ("tau: the drive torque on the runner drivetrain"
                                if setup == "hydraulic" else
                                "tau: the torque the idle IM transmits, -tau_f_im - "
                                "J_im*domega/dt"))}
        keep = [(st["t"] - 0.6, st["t"] + 0.6) for st in steps]
        logs.append(LogSpec(name=f"torquestep_{setup}.parquet", setup=setup, runs=runs,
                            n_rows=n - 1, with_setpoints=True, info=info, keep_out=keep,
                            setpoint_of="a" if setup == "hydraulic" else "b"))
    return logs


def _dtc_log(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> LogSpec:
    p = Program(omega=0.0, tau=0.0)
    p.hold(plan.edge_hold)
    holds = []
    for w in plan.dtc_speeds:
        delta = w - p.values["omega"]
        p.move(max(plan.dtc_speed_ramp, _ramp_time(plan, delta)), omega=w)
        p.hold(plan.dtc_settle)
        p.move(plan.dtc_setpoint_ramp, shape="linear", tau=plan.dtc_setpoints[0])
        for tau in plan.dtc_setpoints:
            p.set(tau=tau)
            t0 = p.t
            p.hold(plan.dtc_hold)
            holds.append({"omega": float(w), "tau_set": float(tau), "t_start": round(t0, 9),
                          "t_end": round(p.t, 9)})
        p.move(plan.dtc_setpoint_ramp, shape="linear", tau=0.0)
    p.hold(plan.edge_hold)
    n = _samples(p.t, dt) + 1
    prog = p.sample(n, dt)
    runs = [emulator_run(tr, rig, n, pi_actuator="b", bandwidth=plan.dtc_bandwidth,
                         omega_ref=prog["omega"], setpoint_a=prog["tau"], enable_a=True)
            for tr in rig.emulator]
    info = {"kind": "dtc_map", "setup": "emulator", "runners": ["runner1", "runner2"],
            "speeds": [float(w) for w in plan.dtc_speeds],
            "setpoints": [float(v) for v in plan.dtc_setpoints], "holds": holds,
            "measures": "tau = airgap torque - tau_f_im(omega) - J_im*domega/dt "
                        "(the AF-PMSM holds the speed)"}
    return LogSpec(name="dtc_map.parquet", setup="emulator", runs=runs, n_rows=n - 1,
                   with_setpoints=True, info=info)


def plan_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """Every time-series log of the synthetic datasets, in the order of :data:`LOG_FILES`."""
    logs = [*_friction_logs(rig, plan, dt), *_coastdown_logs(rig, plan, dt), _dtc_log(rig, plan, dt)]
    if tuple(spec.name for spec in logs) != LOG_FILES:  # pragma: no cover - internal invariant
        raise ComputationError("synthetic rig: the planned logs do not match LOG_FILES")
    return logs


# --------------------------------------------------------------------------------------------
# measurement of a log
# --------------------------------------------------------------------------------------------

@dataclass
class MeasuredLog:
    """A measured log and its ground-truth records.

    Attributes
    ----------
    name : str
        File name.
    frame : pandas.DataFrame
        The log (SPEC §3.3 channels).
    info : dict
        Its ``truth.json["logs"]`` entry.
    outliers : list of dict
        ``{"channel", "t", "row", "delta"}`` (row: 1-based data row of the file).
    gap : dict or None
        ``{"rows_missing", "after_row", "t_before", "t_after"}``.
    """

    name: str
    frame: pd.DataFrame
    info: dict
    outliers: list[dict]
    gap: dict | None


def measure_log(spec: LogSpec, sim: SimulationResult, columns: list[int],
                offsets: dict[str, float], model: MeasurementModel, rng: np.random.Generator,
                with_gap: bool, stop_width: float) -> MeasuredLog:
    """Turn the true signals of a log's drivetrains into the logged table.

    Parameters
    ----------
    spec : LogSpec
        The log.
    sim : SimulationResult
        The simulation holding its drivetrains.
    columns : list of int
        Column of runner 1 and runner 2 in ``sim``.
    offsets : dict
        Zero offset of the torque sensor of ``runner1``, ``runner2`` of the log's setup [N·m].
    model : MeasurementModel
        Acquisition parameters.
    rng : numpy.random.Generator
        The log's random source.
    with_gap : bool
        Drop one run of rows (if the log has room for it outside ``spec.keep_out``).
    stop_width : float
        Smooth sign width of the simulation [rad/s].

    Returns
    -------
    MeasuredLog
    """
    dt = sim.dt
    n_rows = spec.n_rows
    if spec.end_speed is not None:
        w = sim.omega[: n_rows + 1, columns]
        below = np.all(w <= spec.end_speed, axis=1)
        # only after the last release (a log that ramps up from standstill starts below it)
        below &= np.arange(n_rows + 1) * dt > max(spec.info.get("T0", {"": 0.0}).values())
        if not below.any():
            raise ComputationError(f"{spec.name}: the coast-down did not reach "
                                   f"{spec.end_speed} rad/s in the simulated time")
        n_rows = min(n_rows, int(np.argmax(below)) + int(round(0.1 / dt)))
    k = np.arange(n_rows + 1)  # sample 0 is the encoder's reference only
    t_all = sample_times(k, model, rng)
    jitter = t_all - k * dt
    data: dict[str, np.ndarray] = {"t": t_all[1:]}
    torques: dict[str, np.ndarray] = {}
    setpoints: dict[str, np.ndarray] = {}
    truth_extra: dict[str, dict] = {"T": {}, "omega_T0": {}}
    cpr = model.counts_per_rev
    for i, (run, c) in enumerate(zip(spec.runs, columns, strict=True)):
        r = i + 1
        theta = sim.theta[: n_rows + 1, c]
        omega = sim.omega[: n_rows + 1, c]
        angle = theta + omega * jitter + rng.uniform(0.0, 2.0 * np.pi)
        data[f"omega{r}"] = encoder_speed(encoder_counts(angle, cpr), cpr, dt).astype(np.float32)
        tau_true = spec.torque_sign * sensor_torque(
            run, theta[1:], omega[1:], sim.torque_a[1: n_rows + 1, c],
            sim.torque_b[1: n_rows + 1, c], stop_width, t=np.arange(1, n_rows + 1) * dt)
        torques[f"tau{r}"] = torque_sensor(tau_true, spec.torque_sign * offsets[f"runner{r}"],
                                           model, rng)
        command = sim.command_b if spec.setpoint_of == "b" else sim.command_a
        setpoints[f"tau_set{r}"] = command[1: n_rows + 1, c].astype(np.float32)
        if spec.info.get("kind") == "coastdown":
            t0 = spec.info["T0"][f"runner{r}"]
            truth_extra["omega_T0"][f"runner{r}"] = float(omega[int(round(t0 / dt))])
            w_end = spec.info["omega_T"] if spec.setup == "emulator" else 0.01
            after = np.flatnonzero((np.arange(n_rows + 1) * dt > t0) & (omega <= w_end))
            truth_extra["T"][f"runner{r}"] = (round(float(after[0] * dt), 9) if after.size
                                              else None)

    gap = None
    keep = np.ones(n_rows, dtype=bool)
    t_nominal = np.arange(1, n_rows + 1) * dt
    span = draw_gap(t_nominal, model, rng, spec.keep_out) if with_gap else None
    if span is not None:
        keep[span[0]:span[1]] = False
    outliers = draw_outliers(n_rows, sorted(torques), model, rng, exclude=~keep)
    for o in outliers:
        torques[o["channel"]][o["index"]] += o["delta"]
    for name in sorted(torques):
        data[name] = torques[name].astype(np.float32)
    if spec.with_setpoints:
        for name in sorted(setpoints):
            data[name] = setpoints[name]
    order = ["t", "omega1", "omega2", "tau1", "tau2", "tau_set1", "tau_set2"]
    frame = pd.DataFrame({c: data[c][keep] for c in order if c in data})
    row_of = np.cumsum(keep)  # 1-based row in the written file of each kept sample
    records = [{"channel": o["channel"], "t": float(data["t"][o["index"]]),
                "row": int(row_of[o["index"]]), "delta": round(o["delta"], 6)}
               for o in outliers]
    if span is not None:
        missing = np.flatnonzero(~keep)
        gap = {"rows_missing": int(missing.size), "after_row": int(row_of[missing[0]]),
               "t_before": float(data["t"][missing[0] - 1]),
               "t_after": float(data["t"][missing[-1] + 1])}
    info = dict(spec.info)
    info["rows"] = int(len(frame))
    info["duration"] = round(float(n_rows * dt), 9)
    info["channels"] = list(frame.columns)
    info["torque_offset"] = {f"tau{i + 1}": round(spec.torque_sign * offsets[f"runner{i + 1}"], 9)
                             for i in range(len(spec.runs))}
    if info.get("kind") == "coastdown":
        info["omega_T0"] = truth_extra["omega_T0"]
        info["T"] = truth_extra["T"]
    return MeasuredLog(name=spec.name, frame=frame, info=info, outliers=records, gap=gap)


def run_experiments(rig: ReferenceRig, plan: ExperimentPlan, model: MeasurementModel,
                    seed: np.random.SeedSequence, progress: ProgressFn | None = None
                    ) -> tuple[list[MeasuredLog], dict]:
    """Simulate and measure every log of the synthetic datasets.

    Parameters
    ----------
    rig : ReferenceRig
        True physics.
    plan : ExperimentPlan
        The tests.
    model : MeasurementModel
        The acquisition.
    seed : numpy.random.SeedSequence
        Root of every random stream (the same seed gives identical logs).
    progress : callable, optional
        ``progress(done, total)`` during the simulation (in samples).

    Returns
    -------
    logs : list of MeasuredLog
        In the order of :data:`LOG_FILES`, then :data:`TORQUESTEP_FILES`.
    measurement : dict
        ``truth.json["measurement"]`` (acquisition parameters, sensor offsets, outliers, gaps).

    Notes
    -----
    The logs of :data:`LOG_FILES` are simulated together and measured with the random streams
    they had before the torque-step tests were added; the torque-step tests are simulated
    apart, with streams spawned after those, so a seed's earlier logs are unchanged.
    """
    sim_seed, offset_seed, gap_seed, *log_seeds = seed.spawn(3 + len(LOG_FILES))
    step_sim_seed, step_gap_seed, *step_seeds = seed.spawn(2 + len(TORQUESTEP_FILES))
    dt = model.dt
    specs = plan_logs(rig, plan, dt)
    step_specs = torquestep_logs(rig, plan, dt)
    runs, columns = [], []
    for spec in specs:
        columns.append(list(range(len(runs), len(runs) + len(spec.runs))))
        runs.extend(spec.runs)
    step_runs, step_columns = [], []
    for spec in step_specs:
        step_columns.append(list(range(len(step_runs), len(step_runs) + len(spec.runs))))
        step_runs.extend(spec.runs)
    n_main = max(r.n_samples for r in runs)
    n_total = n_main + max(r.n_samples for r in step_runs)

    def main_progress(done: int, total: int) -> None:
        if progress is not None:
            progress(done, n_total)

    def step_progress(done: int, total: int) -> None:
        if progress is not None:
            progress(n_main + done, n_total)

    sim = simulate(runs, dt=dt, substeps=plan.substeps, stop_width=rig.stop_width,
                   torque_limit=plan.torque_limit, feedback_noise=plan.feedback_noise,
                   rng=np.random.default_rng(sim_seed), progress=main_progress)
    step_sim = simulate(step_runs, dt=dt, substeps=plan.substeps, stop_width=rig.stop_width,
                        torque_limit=plan.torque_limit, feedback_noise=plan.feedback_noise,
                        rng=np.random.default_rng(step_sim_seed), progress=step_progress)
    off_rng = np.random.default_rng(offset_seed)
    offsets = {setup: {f"runner{i}": round(float(off_rng.uniform(-model.torque_offset_max,
                                                                 model.torque_offset_max)), 6)
                       for i in (1, 2)} for setup in ("hydraulic", "emulator")}
    gap_rng = np.random.default_rng(gap_seed)
    with_gap = gap_rng.random(len(specs)) < 0.5
    if not with_gap.any():
        with_gap[int(gap_rng.integers(len(specs)))] = True
    logs = [measure_log(spec, sim, cols, offsets[spec.setup], model, np.random.default_rng(s),
                        bool(g), rig.stop_width)
            for spec, cols, s, g in zip(specs, columns, log_seeds, with_gap, strict=True)]
    step_gap = np.random.default_rng(step_gap_seed).random(len(step_specs)) < 0.5
    logs += [measure_log(spec, step_sim, cols, offsets[spec.setup], model,
                         np.random.default_rng(s), bool(g), rig.stop_width)
             for spec, cols, s, g in zip(step_specs, step_columns, step_seeds, step_gap,
                                         strict=True)]
    measurement = {
        **model.to_dict(),
        "torque_offsets": offsets,
        "speed_feedback_noise": float(plan.feedback_noise),
        "outliers": {log.name: log.outliers for log in logs},
        "gaps": {log.name: log.gap for log in logs},
        "notes": ("t: nominal k*dt + jitter, 1 us resolution; omega: encoder count difference "
                  "over the nominal dt; tau: sensor + offset + white noise, 0.01 N*m "
                  "resolution; outliers are single-sample spikes added to tau; a gap is a run of "
                  "missing rows. Truth times (T0, plateaus, holds) are nominal times."),
    }
    return logs, measurement
