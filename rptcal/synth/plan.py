"""The test plan of the synthetic reference rig: what the test engineer does.

:class:`ExperimentPlan` holds the speeds, setpoints, durations and controller tuning of every
synthetic test (the friction staircases of §4.1, the coast-downs, the torque steps and the DTC map
of §4.2); its defaults are the plan of the shipped datasets, :meth:`ExperimentPlan.quick` a short
one of the same structure. :func:`rptcal.synth.vary` draws the shapes of a seed other than 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.errors import ComputationError

__all__ = ["ExperimentPlan", "RELEASE_STYLES"]

#: How a coast-down's drive lets go (:class:`ExperimentPlan` ``release_styles``).
RELEASE_STYLES = ("drop", "ramp", "zero")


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
