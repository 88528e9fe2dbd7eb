"""Fidelity measures of an emulation: what the drivetrain does, next to the hydraulic setup.

The emulator is judged by the motion it produces, not by the torque it computes (issue: eq. (9)
inside a closed speed loop). Every measure is taken the same way on the emulated drivetrain
(``omega1``, ``omega2``, the emulator rig's true speeds) and on the hydraulic-setup reference model
(``omega1_ref_model``, ``omega2_ref_model``), under the same references and controllers:

* :func:`step_responses`: per speed step of a runner's reference, the overshoot [%], the 2 %
  settling time [s] and the damping ratio of the second-order system with that overshoot,
  ζ = −ln(M)/√(π² + ln²M) for the overshoot fraction M;
* :func:`steady_noise`: per settled window, the standard deviation of the speed (the ripple the
  emulation adds) and of the drive setpoint and the AF-PMSM torque;
* :func:`apparent_inertia`: under a multisine or chirp excitation, the drivetrain's mechanical
  impedance Z(jω) = (τ_h − τ_m)(jω)/ω(jω), i.e. J_app(f) = Im Z/(2πf) and the damping
  c(f) = Re Z [N·m·s/rad]; for the hydraulic setup (eq. 7) Z = J_a·jω + ∂τ_fa/∂ω, so J_app = J_a
  at every frequency, and the emulated drivetrain must show the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["step_responses", "steady_noise", "apparent_inertia", "damping_from_overshoot",
           "SETTLE_BAND"]

#: Band of the settling time, a fraction of the step [-].
SETTLE_BAND = 0.02
#: Smallest reference change counted as a step [rad/s].
_MIN_STEP = 0.5


def damping_from_overshoot(overshoot: float) -> float:
    """Damping ratio of the second-order system with this overshoot (fraction, not %) [-].

    ζ = −ln(M)/√(π² + ln²(M)); 1 for no overshoot.

    >>> round(damping_from_overshoot(0.163), 3)
    0.5
    """
    if not overshoot > 0.0:
        return 1.0
    if overshoot >= 1.0:
        return 0.0
    lm = math.log(overshoot)
    return -lm / math.sqrt(math.pi**2 + lm * lm)


def _one_step(t: np.ndarray, w: np.ndarray, t0: float, t1: float, before: float,
              after: float) -> dict[str, float]:
    sel = (t >= t0) & (t < t1)
    if np.count_nonzero(sel) < 10:
        return {"overshoot": math.nan, "settling_time": math.nan, "damping": math.nan}
    delta = after - before
    ts, ws = t[sel], w[sel]
    sign = 1.0 if delta > 0 else -1.0
    over = float(np.max(sign * (ws - after)) / abs(delta))
    over = max(over, 0.0)
    outside = np.flatnonzero(np.abs(ws - after) > SETTLE_BAND * abs(delta))
    settle = float(ts[outside[-1]] - t0 + (ts[1] - ts[0])) if outside.size else 0.0
    if outside.size and outside[-1] == ts.size - 1:
        settle = math.nan                   # never settled inside the segment
    return {"overshoot": 100.0 * over, "settling_time": settle,
            "damping": damping_from_overshoot(over)}


def step_responses(data: dict[str, np.ndarray], end: float | None = None) -> list[dict[str, Any]]:
    """Overshoot, settling time and damping of every speed step, emulated and hydraulic setup.

    Parameters
    ----------
    data : dict
        Run columns (``t``, ``omega_ref1/2``, ``omega1/2``, ``omega1_ref_model``…).
    end : float, optional
        End of the stepped part (the release) [s].

    Returns
    -------
    list of dict
        Per step: ``runner``, ``t`` [s], ``from``, ``to`` [rad/s], ``overshoot`` [%],
        ``settling_time`` [s], ``damping`` [-] (emulated) and the same with ``_ref_model``
        (hydraulic setup), and ``overshoot_gap`` = emulated − hydraulic [percentage points].
    """
    t = np.asarray(data["t"], dtype=float)
    stop = float(t[-1]) + (t[1] - t[0] if t.size > 1 else 0.0) if end is None else float(end)
    out = []
    for i in (1, 2):
        ref = np.asarray(data[f"omega_ref{i}"], dtype=float)
        jumps = np.flatnonzero(np.abs(np.diff(ref)) >= _MIN_STEP) + 1
        jumps = [j for j in jumps if t[j] < stop]
        for n, j in enumerate(jumps):
            t0 = float(t[j])
            t1 = float(t[jumps[n + 1]]) if n + 1 < len(jumps) else stop
            before, after = float(ref[j - 1]), float(ref[j])
            seg = np.abs(ref[(t >= t0) & (t < t1)] - after) < 1e-9
            if not np.all(seg):
                continue                        # a ramp or an excitation, not a step
            row: dict[str, Any] = {"runner": i, "t": t0, "from": before, "to": after}
            emu = _one_step(t, np.asarray(data[f"omega{i}"]), t0, t1, before, after)
            ref_m = _one_step(t, np.asarray(data[f"omega{i}_ref_model"]), t0, t1, before, after)
            row.update(emu)
            row.update({f"{k}_ref_model": v for k, v in ref_m.items()})
            row["overshoot_gap"] = emu["overshoot"] - ref_m["overshoot"]
            out.append(row)
    return out


def steady_noise(data: dict[str, np.ndarray], windows) -> list[dict[str, float]]:
    """Per settled window: standard deviations of speed, setpoint and AF-PMSM torque.

    Parameters
    ----------
    data : dict
        Run columns.
    windows : list of (float, float)
        Settled windows [s].

    Returns
    -------
    list of dict
        ``t_start``, ``t_end`` [s]; per runner ``omega{i}_std``, ``omega{i}_std_ref_model``
        [rad/s], ``tau_set{i}_std``, ``tau_m{i}_std`` [N·m].
    """
    t = np.asarray(data["t"], dtype=float)
    out = []
    for t0, t1 in windows:
        sel = (t >= t0 - 1e-12) & (t < t1 - 1e-12)
        if np.count_nonzero(sel) < 10:
            continue
        row = {"t_start": float(t0), "t_end": float(t1)}
        for i in (1, 2):
            row[f"omega{i}_std"] = float(np.std(data[f"omega{i}"][sel]))
            row[f"omega{i}_std_ref_model"] = float(np.std(data[f"omega{i}_ref_model"][sel]))
            row[f"tau_set{i}_std"] = float(np.std(data[f"tau_set{i}"][sel]))
            row[f"tau_m{i}_std"] = float(np.std(data[f"tau_m{i}"][sel]))
        out.append(row)
    return out


def _impedance(t, net, w, freqs):
    """Z(f) = NET(f)/W(f) at the given frequencies by single-bin DFTs over the whole window."""
    dt = t[1] - t[0]
    tt = t - t[0]
    e = np.exp(-2j * np.pi * np.outer(freqs, tt))
    n = e @ (net - net.mean()) * dt
    v = e @ (w - w.mean()) * dt
    return n / v


def _chirp_impedance(t, net, w, freqs):
    from scipy.signal import csd, welch

    fs = 1.0 / (t[1] - t[0])
    nper = int(min(t.size, 2 ** int(math.log2(max(256, t.size / 4)))))
    f, pxy = csd(w, net, fs=fs, nperseg=nper)
    _, pxx = welch(w, fs=fs, nperseg=nper)
    z = pxy / pxx
    return np.interp(freqs, f, z.real) + 1j * np.interp(freqs, f, z.imag)


def apparent_inertia(data: dict[str, np.ndarray], excitation: dict[str, Any]) -> dict[str, Any] | None:
    """Apparent inertia and damping against frequency, emulated and hydraulic setup.

    Parameters
    ----------
    data : dict
        Run columns (``t``, ``tau_h1/2``, ``tau_m1/2``, ``omega1/2``, ``omega{i}_ref_model``).
    excitation : dict
        The scenario's ``[excitation]`` (signal, f_min, f_max, lines, start, stop) with ``stop``
        resolved.

    Returns
    -------
    dict or None
        ``frequency`` [Hz] and per runner ``J_app``, ``J_app_ref_model`` [kg·m²], ``damping``,
        ``damping_ref_model`` [N·m·s/rad] (the drivetrains' own inertia and damping) and
        ``J_pmsm_seen``, ``damping_pmsm_seen`` (+ ``_ref_model``): Im and Re of Z_m = −τ_m/ω,
        what the AF-PMSM drives, the hydraulic torque and water column included; None if the
        window is too short.

    Notes
    -----
    The hydraulic-setup model's inertia is measured from its own τ_h and τ_m
    (``tau_h{i}_ref_model``, ``tau_m{i}_ref_model``): Z_a = (τ_h − τ_m)/ω. The emulated
    drivetrain's hydraulic torque is not observable (the emulator computes τ_h for the time it
    acts, a prediction horizon later), so its inertia is that of the hydraulic setup plus the
    difference of what the two AF-PMSMs see, Z_a + (Z_m,emu − Z_m,a): only the motion of the
    emulated drivetrain and the torque of the machine under test enter, not the emulator's own
    numbers. Without the hydraulic-setup columns the emulator's τ_h is used instead (a
    comparison only). τ_m is the torque commanded to the AF-PMSM drives, whose current-loop lag
    (both setups alike) is part of what is measured.
    """
    t = np.asarray(data["t"], dtype=float)
    start, stop = float(excitation["start"]), float(excitation["stop"])
    # leave the first 10 % (or one period of f_min for a multisine) for the transient
    f_min = float(excitation["f_min"])
    if excitation.get("signal", "multisine") == "multisine":
        period = 1.0 / f_min
        n_per = math.floor((stop - start) / period + 1e-9)
        if n_per < 2:
            return None
        a, b = start + period, start + n_per * period
        from rptcal.runtime.scenario import Excitation

        exc = Excitation(signal="multisine", f_min=f_min, f_max=float(excitation["f_max"]),
                         lines=int(excitation["lines"]), start=start, stop=stop)
        freqs = exc.frequencies()
        method = _impedance
    else:
        a, b = start + 0.05 * (stop - start), stop
        freqs = np.geomspace(f_min, float(excitation["f_max"]), 16)
        method = _chirp_impedance
    sel = (t >= a - 1e-12) & (t < b - 1e-12)
    if np.count_nonzero(sel) < 100:
        return None
    out: dict[str, Any] = {"frequency": [float(f) for f in freqs], "t_range": [a, b]}
    w_f = 2 * np.pi * freqs
    col = {k: np.asarray(v, dtype=float)[sel] for k, v in data.items()
           if k != "t" and np.ndim(v) == 1 and len(v) == t.size}
    for i in (1, 2):
        # what the AF-PMSM sees: Z_m = −τ_m/ω, hydraulic torque and water column included
        zm = method(t[sel], -col[f"tau_m{i}"], col[f"omega{i}"], freqs)
        row: dict[str, Any] = {"J_pmsm_seen": (zm.imag / w_f).tolist(),
                               "damping_pmsm_seen": zm.real.tolist()}
        if f"tau_h{i}_ref_model" in col:
            zr = method(t[sel], col[f"tau_h{i}_ref_model"] - col[f"tau_m{i}_ref_model"],
                        col[f"omega{i}_ref_model"], freqs)
            zmr = method(t[sel], -col[f"tau_m{i}_ref_model"], col[f"omega{i}_ref_model"], freqs)
            # the emulated drivetrain's inertia: the hydraulic setup's, plus the difference of
            # what the AF-PMSMs of the two setups see (the same water acts on both)
            z = zr + (zm - zmr)
            row["J_pmsm_seen_ref_model"] = (zmr.imag / w_f).tolist()
            row["damping_pmsm_seen_ref_model"] = zmr.real.tolist()
            row["J_app_ref_model"] = (zr.imag / w_f).tolist()
            row["damping_ref_model"] = zr.real.tolist()
        else:
            # no hydraulic-setup model: the emulator's own τ_h, which it computes for the time
            # it acts (the prediction horizon later), so this reads the emulated inertia low by
            # ≈ h·Im(∂τ_h/∂ω)-type terms; a comparison, not a measurement
            z = method(t[sel], col[f"tau_h{i}"] - col[f"tau_m{i}"], col[f"omega{i}"], freqs)
        row["J_app"] = (z.imag / w_f).tolist()
        row["damping"] = z.real.tolist()
        out[f"runner{i}"] = row
    return out
