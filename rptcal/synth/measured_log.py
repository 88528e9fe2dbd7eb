"""A simulated log, measured: the logged table of SPEC §3.3 and its ground-truth records.

:func:`measure_log` turns the true signals of a log's drivetrains (:mod:`rptcal.synth.simulation`)
into what the rig's logger writes, with the acquisition of :mod:`rptcal.synth.measurement`
(encoder, torque sensor, sample-time jitter, outliers, one gap in some logs), and records what was
added (offsets, outlier rows and times, the gap) for ``truth.json``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from rptcal.errors import ComputationError
from rptcal.synth.drivetrain import sensor_torque
from rptcal.synth.logspec import LogSpec
from rptcal.synth.measurement import (
    MeasurementModel,
    draw_gap,
    draw_outliers,
    encoder_counts,
    encoder_speed,
    sample_times,
    torque_sensor,
)
from rptcal.synth.simulation import SimulationResult

__all__ = ["MeasuredLog", "measure_log"]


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
