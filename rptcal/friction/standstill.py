"""The zero of a torque sensor from the standstills of a log (``fit-friction --offset auto``).

With the drive at rest the sensor reads its own offset; the stretches of a friction or
coast-down log at which the encoder speed is exactly 0 for long enough give it
(:func:`standstill_zero`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["STANDSTILL_MIN", "standstill_zero"]

#: Shortest standstill (speed exactly 0) used as a zero reference of the torque sensor [s];
#: the first and last 0.25 s of it are left out (the drive settling).
STANDSTILL_MIN = 2.0


def standstill_zero(t, omega, tau) -> tuple[float, float, float] | None:
    """Zero level of the torque sensor from the standstill stretches of a log.

    Stretches of at least :data:`STANDSTILL_MIN` s in which the encoder speed is exactly 0,
    less 0.25 s at each end; their samples' mean, with a standard error from 0.1-s block means
    (the torque noise may be coloured by a speed controller).

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : array_like
        Encoder speed [rad/s].
    tau : array_like
        Sensor torque [N·m].

    Returns
    -------
    tuple of float or None
        ``(offset, standard error, seconds used)`` [N·m], [N·m], [s]; None without a usable
        standstill.
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega)
    y = np.asarray(tau)      # float32 logs stay float32: only the standstill is converted
    # the standstill samples are few in a friction log: find their runs on their indices
    # (one pass over the log instead of the four of a diff of the whole mask)
    idx = np.flatnonzero(w == 0)
    if idx.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = idx[np.concatenate(([0], breaks + 1))]
    stops = idx[np.concatenate((breaks, [idx.size - 1]))] + 1
    long = (stops - starts >= 2) & (t[stops - 1] - t[starts] >= STANDSTILL_MIN)
    blocks = []
    used = 0.0
    for a, b in zip(starts[long].tolist(), stops[long].tolist(), strict=True):
        sel = (t[a:b] >= t[a] + 0.25) & (t[a:b] <= t[b - 1] - 0.25)
        seg = np.asarray(y[a:b][sel], dtype=float)
        seg = seg[np.isfinite(seg)]
        med = np.median(seg)
        mad = 1.4826 * np.median(np.abs(seg - med)) + 1e-12
        seg = seg[np.abs(seg - med) <= 6.0 * mad]          # torque spikes out
        dt = float(np.median(np.diff(t[a:b])))
        nb = max(1, int(round(0.1 / dt)))
        k = seg.size // nb
        if k >= 2:
            blocks.append(seg[: k * nb].reshape(k, nb).mean(axis=1))
            used += k * nb * dt
    if not blocks:
        return None
    m = np.concatenate(blocks)
    return float(m.mean()), float(m.std(ddof=1) / math.sqrt(m.size)), used
