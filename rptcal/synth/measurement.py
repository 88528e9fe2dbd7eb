"""How the synthetic rig is measured: encoder, torque sensor, sample times, outliers and gaps.

The acquisition of the paper's rig (§2) runs on a dSpace MicroLabBox at 1 kHz. This module turns the
true signals of a simulation into what such a logger writes (SPEC §3.3):

* **Speed**: a 1024-pulse incremental encoder read in quadrature gives 4096 counts per revolution.
  The count is ``floor(θ·4096/2π)`` of the true shaft angle at each sample, and the logged speed is
  the count difference over the nominal sample period,
  ``ω = Δcount·2π/(4096·Δt)``: it takes only multiples of ``2π/(4096·1 ms) ≈ 1.534`` rad/s.
* **Torque**: an HBK T40B 500 N·m flange (accuracy class 0.05 % of M_n = 0.25 N·m). Its 10 kHz ± 5 kHz
  frequency output gives 10 Hz per N·m; a period measurement at 1 kHz with a 100 MHz time base
  resolves about 0.1 N·m, and together with electronic noise and the torsional vibration of the
  double-cardanic coupling this gives the white noise of std 0.2 N·m used here (0.04 % of M_n,
  inside the accuracy class). Each sensor also has a constant zero offset, drawn uniformly within
  ±0.08 N·m (0.016 % of M_n, well within 0.05 %). Values are logged with 0.01 N·m resolution.
* **Sample times**: the nominal 1 ms grid plus a few µs of task jitter (normal, std 2 µs, clipped
  to ±8 µs; t stays strictly increasing), stored with the 1 µs resolution of the acquisition timer.
* **Outliers**: a handful per log (3–6), single-sample torque spikes of 20–60 N·m of either sign.
* **Gaps**: in some logs one run of 30–80 consecutive missing rows (a logger buffer overrun).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "MeasurementModel",
    "encoder_counts",
    "encoder_speed",
    "sample_times",
    "torque_sensor",
    "draw_outliers",
    "draw_gap",
]


@dataclass(frozen=True)
class MeasurementModel:
    """Parameters of the acquisition (module docstring gives the reasons for the values).

    Parameters
    ----------
    dt : float
        Nominal sample period [s].
    encoder_ppr : int
        Encoder pulses per revolution; quadrature gives ``4·ppr`` counts [-].
    torque_noise_std : float
        Torque sensor white noise [N·m].
    torque_offset_max : float
        Bound of the uniformly drawn zero offset of each torque sensor [N·m].
    torque_resolution : float
        Logged torque resolution [N·m].
    time_resolution : float
        Resolution of the logged time stamps [s].
    jitter_std, jitter_max : float
        Sample-time jitter: normal std and clip bound [s].
    outliers_min, outliers_max : int
        Number of torque outliers per log, drawn uniformly in this range (inclusive) [-].
    outlier_min, outlier_max : float
        Outlier magnitude range [N·m].
    gap_min, gap_max : float
        Duration range of the one gap of a log that has one [s].
    """

    dt: float = 1e-3
    encoder_ppr: int = 1024
    torque_noise_std: float = 0.2
    torque_offset_max: float = 0.08
    torque_resolution: float = 0.01
    time_resolution: float = 1e-6
    jitter_std: float = 2e-6
    jitter_max: float = 8e-6
    outliers_min: int = 3
    outliers_max: int = 6
    outlier_min: float = 20.0
    outlier_max: float = 60.0
    gap_min: float = 0.03
    gap_max: float = 0.08

    @property
    def counts_per_rev(self) -> int:
        """Quadrature counts per revolution [-]."""
        return 4 * int(self.encoder_ppr)

    @property
    def speed_quantum(self) -> float:
        """The step of the logged speed, ``2π/(counts_per_rev·dt)`` [rad/s]."""
        return 2.0 * np.pi / (self.counts_per_rev * self.dt)

    def to_dict(self) -> dict:
        """Parameters plus the derived counts per revolution and speed quantum."""
        d = {k: (int(v) if isinstance(v, int) else float(v)) for k, v in asdict(self).items()}
        d["counts_per_rev"] = self.counts_per_rev
        d["speed_quantum"] = float(self.speed_quantum)
        return d


def encoder_counts(theta: np.ndarray, counts_per_rev: int) -> np.ndarray:
    """Quadrature encoder count of a shaft angle, ``floor(θ·counts/2π)``.

    Parameters
    ----------
    theta : array_like
        True shaft angle (including the encoder's mounting offset) [rad].
    counts_per_rev : int
        Counts per revolution [-].

    Returns
    -------
    numpy.ndarray
        Counts (int64) [-].
    """
    return np.floor(np.asarray(theta, dtype=float) * (counts_per_rev / (2.0 * np.pi))
                    ).astype(np.int64)


def encoder_speed(counts: np.ndarray, counts_per_rev: int, dt: float) -> np.ndarray:
    """Speed from successive encoder counts over the nominal period, ``Δcount·2π/(counts·Δt)``.

    Parameters
    ----------
    counts : array_like
        Encoder counts, one per sample; the first sample is only the reference of the second.
    counts_per_rev : int
        Counts per revolution [-].
    dt : float
        Nominal sample period [s].

    Returns
    -------
    numpy.ndarray
        Speed, one value fewer than ``counts`` [rad/s].
    """
    c = np.asarray(counts, dtype=np.int64)
    return np.diff(c).astype(float) * (2.0 * np.pi / (counts_per_rev * dt))


def sample_times(k: np.ndarray, model: MeasurementModel, rng: np.random.Generator) -> np.ndarray:
    """Logged time stamps: nominal ``k·dt`` plus clipped normal jitter, rounded to the timer.

    Parameters
    ----------
    k : array_like of int
        Sample indices [-].
    model : MeasurementModel
        Acquisition parameters (period, jitter, timer resolution).
    rng : numpy.random.Generator
        Source of the jitter.

    Returns
    -------
    numpy.ndarray
        Strictly increasing times [s].
    """
    k = np.asarray(k)
    jitter = np.clip(rng.normal(0.0, model.jitter_std, k.size), -model.jitter_max,
                     model.jitter_max)
    t = k * model.dt + jitter
    return _quantise(t, model.time_resolution)


def _quantise(x: np.ndarray, resolution: float) -> np.ndarray:
    """Round to a multiple of ``resolution`` (to decimals when it is a power of ten)."""
    decimals = -math.log10(resolution)
    if abs(decimals - round(decimals)) < 1e-9:
        return np.round(x, int(round(decimals)))
    return np.round(x / resolution) * resolution


def torque_sensor(tau: np.ndarray, offset: float, model: MeasurementModel,
                  rng: np.random.Generator) -> np.ndarray:
    """Torque sensor reading: true torque + offset + white noise, at the logged resolution.

    Parameters
    ----------
    tau : array_like
        True shaft torque at the sensor [N·m].
    offset : float
        The sensor's zero offset [N·m].
    model : MeasurementModel
        Acquisition parameters (noise, resolution).
    rng : numpy.random.Generator
        Source of the noise.

    Returns
    -------
    numpy.ndarray
        Measured torque [N·m].
    """
    tau = np.asarray(tau, dtype=float)
    measured = tau + offset + rng.normal(0.0, model.torque_noise_std, tau.size)
    return _quantise(measured, model.torque_resolution)


def draw_outliers(n_rows: int, channels: list[str], model: MeasurementModel,
                  rng: np.random.Generator, exclude: np.ndarray | None = None) -> list[dict]:
    """Choose the torque outliers of a log.

    Parameters
    ----------
    n_rows : int
        Rows of the log [-].
    channels : list of str
        Torque channels that may carry an outlier.
    model : MeasurementModel
        Acquisition parameters (number and size of the outliers).
    rng : numpy.random.Generator
        Source of the rows, channels and spikes.
    exclude : numpy.ndarray of bool, optional
        Rows that must not carry one (e.g. rows dropped by a gap).

    Returns
    -------
    list of dict
        ``{"index", "channel", "delta"}`` sorted by index: the 0-based row in the un-gapped log,
        the channel and the added spike [N·m].
    """
    n = int(rng.integers(model.outliers_min, model.outliers_max + 1))
    allowed = np.ones(n_rows, dtype=bool)
    allowed[:2] = allowed[-2:] = False
    if exclude is not None:
        allowed &= ~exclude
    rows = np.sort(rng.choice(np.flatnonzero(allowed), size=n, replace=False))
    out = []
    for row in rows:
        channel = channels[int(rng.integers(len(channels)))]
        delta = float(rng.uniform(model.outlier_min, model.outlier_max) * rng.choice([-1.0, 1.0]))
        out.append({"index": int(row), "channel": channel, "delta": delta})
    return out


def draw_gap(t_nominal: np.ndarray, model: MeasurementModel, rng: np.random.Generator,
             keep_out: list[tuple[float, float]] = ()) -> tuple[int, int] | None:
    """Choose one run of missing rows, away from the ends (2 s, or a quarter of a short log)
    and from the ``keep_out`` windows.

    Parameters
    ----------
    t_nominal : numpy.ndarray
        Nominal time of each row [s].
    model : MeasurementModel
        Acquisition parameters (duration range of a gap).
    rng : numpy.random.Generator
        Source of the gap's length and place.
    keep_out : list of (float, float)
        Time windows the gap must not touch [s].

    Returns
    -------
    tuple of int or None
        ``(first, stop)``: rows ``first:stop`` (0-based) are missing; None if the log is too
        short for a gap outside the windows.
    """
    n = int(round(rng.uniform(model.gap_min, model.gap_max) / model.dt))
    margin = min(2.0, 0.25 * float(t_nominal[-1] - t_nominal[0]))
    t0, t1 = float(t_nominal[0]) + margin, float(t_nominal[-1]) - margin - n * model.dt
    for _ in range(1000 if t1 > t0 else 0):
        start = rng.uniform(t0, t1)
        stop = start + n * model.dt
        if all(stop < a or start > b for a, b in keep_out):
            first = int(np.searchsorted(t_nominal, start))
            return first, first + n
    return None
