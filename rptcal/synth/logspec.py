"""One log of the synthetic datasets as planned: its drivetrain runs, channels and ground truth.

Each kind of test (:mod:`~rptcal.synth.staircases`, :mod:`~rptcal.synth.coastdowns`,
:mod:`~rptcal.synth.torque_steps`, :mod:`~rptcal.synth.dtc_map`) plans its logs as
:class:`LogSpec`: the runs to simulate, how the logged channels are formed from them and the
log's ``truth.json`` entry. :func:`run_extras` is what every test shares of a seed's drawn shapes
(:func:`rptcal.synth.vary`): the Stribeck term and the friction drift of its runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rptcal.synth.drivetrain import DrivetrainRun
from rptcal.synth.plan import ExperimentPlan

__all__ = ["LogSpec", "run_extras"]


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


def run_extras(plan: ExperimentPlan, n: int, dt: float) -> dict:
    """The Stribeck term and the friction drift of the runs of a log of ``n`` samples."""
    out: dict = {}
    if plan.stribeck[0]:
        out["stribeck"] = plan.stribeck
    if plan.friction_drift:
        duration = (n - 1) * dt
        out["drift"] = plan.friction_drift / duration
        out["drift_t0"] = 0.5 * duration
    return out
