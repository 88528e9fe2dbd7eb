"""Reference programs of the synthetic tests: speed and setpoint profiles sampled at 1 kHz.

A :class:`Program` is built from holds, steps and cosine or linear ramps, channel by channel, and
sampled at the acquisition's instants ``k·dt``. :func:`ramp_time` is the duration of a cosine
speed ramp within the plan's peak acceleration; :func:`samples` the number of samples of a span.
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.synth.plan import ExperimentPlan

__all__ = ["Program", "ramp_time", "samples"]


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


def ramp_time(plan: ExperimentPlan, delta: float) -> float:
    """Cosine ramp duration: at least ``step_ramp``, peak acceleration at most ``max_accel``."""
    return max(plan.step_ramp, 0.5 * math.pi * abs(delta) / plan.max_accel)


def samples(duration: float, dt: float) -> int:
    """Samples ``k·dt``, k = 0, 1, …, that span ``duration`` (both ends) [-]."""
    return int(math.ceil(duration / dt - 1e-9)) + 1
