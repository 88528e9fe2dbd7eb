"""The test shapes a seed draws (every seed but 0): holds, ramps, release styles, offsets, friction.

Seed 0 draws nothing (the shipped datasets); :func:`vary` draws the rest, listed in
``truth.json["variation"]``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rptcal.synth.measurement import MeasurementModel
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.truth import plain

__all__ = ["vary"]


def vary(plan: ExperimentPlan, measurement: MeasurementModel, rng: np.random.Generator
         ) -> tuple[ExperimentPlan, MeasurementModel, dict]:
    """Draw the test shapes of a seed other than 0 (seed 0 keeps the plan as it is).

    Drawn, uniformly: the peak acceleration of the ramp from standstill to each coast-down's
    start speed (10–60 rad/s²) and of the staircases' ramps (15–60 rad/s²); the hold at the
    start speed before each release (0–10 s, per coast-down and runner); the release style per
    coast-down and runner (``"drop"``: setpoint to 0, in the emulator with the drive switched
    off; ``"ramp"``: a linear ramp of the setpoint to 0 over 0.2–2 s, then drive off); the
    standstill at the ends of the staircases (3–5 s, with the driving machine's speed control
    off, so that ``fit-friction`` takes the sensor's zero from it); the bound of the sensor
    offsets (0.05–0.5 N·m); a Stribeck term of every machine's friction (amplitude 0–50 % of
    β, width 0.2–0.6 rad/s: far below the lowest plateau, so the truth α, β stay those of
    eq. 10); and a linear drift of every friction torque
    over each log (−0.3 … +0.3 %, centred on the log's middle, so the log's mean friction is the
    truth). The release style ``"zero"`` (the IM drive merely commanded to 0 N·m, its torque
    error acting) is not drawn: it is a mistake ``identify-inertia`` detects, not a shape whose
    inertia can be recovered.

    Parameters
    ----------
    plan : ExperimentPlan
        The plan to vary (its speeds and durations otherwise kept).
    measurement : MeasurementModel
        The acquisition to vary (the offset bound).
    rng : numpy.random.Generator
        The seed's random source of the shapes.

    Returns
    -------
    plan : ExperimentPlan
    measurement : MeasurementModel
    drawn : dict
        The drawn values (``truth.json["variation"]``).
    """
    def u(lo, hi):
        return round(float(rng.uniform(lo, hi)), 6)

    styles = tuple(tuple(str(rng.choice(("drop", "ramp"))) for _ in range(2)) for _ in range(3))
    drawn = {
        "coastdown_accel": u(10.0, 60.0), "max_accel": u(15.0, 60.0),
        "coastdown_holds": tuple((u(0.0, 10.0), u(0.0, 10.0)) for _ in range(3)),
        "release_styles": styles, "release_ramp": u(0.2, 2.0), "edge_hold": u(3.0, 5.0),
        "stribeck": (u(0.0, 0.5), u(0.2, 0.6)), "friction_drift": u(-0.003, 0.003),
        "edge_drive_off": True,
    }
    offset_max = u(0.05, 0.5)
    return (replace(plan, **drawn), replace(measurement, torque_offset_max=offset_max),
            plain({**drawn, "torque_offset_max": offset_max}))
