"""The result of a closed-loop emulation run (SPEC §6): the time series and its summary.

A :class:`Run` holds one row per sample with the columns of SPEC §6 (:data:`RUN_COLUMNS`)::

    t, omega_ref1, omega_ref2, omega1, omega2, domega1, domega2, Q, lambda1, lambda2, zeta,
    Ch1, Ch2, eta1, eta2, h1, h2, tau_h1, tau_h2, tau_r1, tau_r2, tau_set1, tau_set2,
    tau_m1, tau_m2, fault, omega1_ref_model, omega2_ref_model, Q_ref_model

``omega1``, ``omega2`` are the emulator rig's drivetrain speeds, ``domega`` the emulator's filtered
dω/dt, ``Q`` … ``tau_r`` the emulator's model (eq. 1–3, 9), ``tau_set`` the DTC-calibrated,
limited setpoints sent to the drives, ``tau_m`` the AF-PMSM torques (braking positive), ``fault``
the emulator's latched fault code (0: healthy), and the ``*_ref_model`` columns the hydraulic-setup
reference under the same references and controllers. The torque-sensor reading of the emulator rig
is kept as the extra columns ``tau1``, ``tau2`` (:data:`EXTRA_COLUMNS`; the drive's delivered
torque, for the DTC check of Fig. 10), written only on request.

:meth:`Run.summary` is the ``--json`` of ``rptcal emulate``: ``steady`` (per constant-reference
segment, the means over its settled window), ``tracking`` (RMS and largest difference of the
emulated ω and Q from the reference model), ``inertia`` (eq. 11 on the coast-down after
``release_at`` with the hydraulic setup's friction τ_fa — after the release τ_m = τ_h = 0, so the
emulated drivetrain must decelerate like the hydraulic one and the inertia it shows,
J_seen = ∫τ_fa dt / Δω, must equal J_a) and ``timing`` (wall time per step).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rptcal.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["RUN_COLUMNS", "EXTRA_COLUMNS", "Run"]

RUN_COLUMNS = ("t", "omega_ref1", "omega_ref2", "omega1", "omega2", "domega1", "domega2", "Q",
               "lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2", "h1", "h2", "tau_h1",
               "tau_h2", "tau_r1", "tau_r2", "tau_set1", "tau_set2", "tau_m1", "tau_m2", "fault",
               "omega1_ref_model", "omega2_ref_model", "Q_ref_model")
#: Extras beyond SPEC §6 (an older run file may lack them): the sensor torques, the excitation, the
#: reference model's torques and ``extrapolated``, the warning state (1: the four-quadrant lookup
#: used nodes that ``build-tables`` extended beyond every CFD run, issue #16).
EXTRA_COLUMNS = ("tau1", "tau2", "excitation", "tau_h1_ref_model", "tau_h2_ref_model",
                 "tau_m1_ref_model", "tau_m2_ref_model", "extrapolated")
#: Columns stored as integers: the fault code and the warning state (1: the four-quadrant lookup
#: used nodes beyond every CFD run, issue #16).
_INTEGER_COLUMNS = ("fault", "extrapolated")
#: Relative change of a reference below which it counts as constant (reading a run file).
_CONST_RTOL = 1e-9
#: The coast-down of eq. (11) ends at this fraction of the release speed (or the end of the run).
OMEGA_END_FRACTION = 0.05
#: Time after the release from which ``J_seen_settled`` is evaluated (see :meth:`Run.inertia`) [s].
RELEASE_SETTLE = 0.2


def _eq11(t: np.ndarray, omega: np.ndarray, friction) -> float:
    """Eq. (11) over the whole of ``t`` (:func:`rptcal.inertia.inertia_eq11`); NaN if ω did not
    fall."""
    from rptcal.errors import ComputationError
    from rptcal.inertia import inertia_eq11

    try:
        return float(inertia_eq11(t, omega, friction, float(t[0]), float(t[-1]),
                                  omega_T0=float(omega[0]), omega_T=float(omega[-1]))[0])
    except ComputationError:
        return math.nan


def _stats(err: np.ndarray) -> dict[str, float]:
    err = err[np.isfinite(err)]
    if err.size == 0:
        return {"rms": math.nan, "max": math.nan}
    return {"rms": float(np.sqrt(np.mean(err**2))), "max": float(np.max(np.abs(err)))}


@dataclass
class Run:
    """A closed-loop run: the columns of SPEC §6 and what its summary needs.

    Parameters
    ----------
    data : dict
        Column name → 1-D array; at least :data:`RUN_COLUMNS`.
    release_at : float or None
        Start of the coast-down [s].
    steady_windows : list of (float, float), optional
        Settled windows of the constant-reference segments [s]; found from ``omega_ref1``,
        ``omega_ref2`` when omitted.
    J_a : (float, float) or None
        Hydraulic-setup inertia, for the inertia check [kg·m²].
    friction_a : (LinearFriction, LinearFriction) or None
        τ_fa, eq. (10), for eq. (11).
    wall_time : float or None
        Wall time of the simulation [s].
    backend : str
        ``numba`` or ``python`` (how the kernels ran).
    meta : dict
        Free metadata (scenario, bundle).
    """

    data: dict[str, np.ndarray]
    release_at: float | None = None
    steady_windows: list[tuple[float, float]] | None = None
    J_a: tuple[float, float] | None = None
    friction_a: tuple | None = None
    wall_time: float | None = None
    backend: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = [c for c in RUN_COLUMNS if c not in self.data]
        if missing:
            raise InputError(f"run: missing column(s) {', '.join(missing)}")
        n = len(self.data["t"])
        for name, col in self.data.items():
            if len(col) != n:
                raise InputError(f"run: column '{name}' has {len(col)} rows, expected {n}")

    def __len__(self) -> int:
        return int(len(self.data["t"]))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    # -- tables --------------------------------------------------------------------------------

    def to_frame(self, extras: bool = False) -> pd.DataFrame:
        """The run as a DataFrame with the columns of SPEC §6 (``fault`` as integers).

        Parameters
        ----------
        extras : bool
            Also the columns of :data:`EXTRA_COLUMNS` present in the run.
        """
        import pandas as pd

        return pd.DataFrame(self._columns(extras, copy=True))

    def _columns(self, extras: bool, *, copy: bool = False) -> dict[str, np.ndarray]:
        """The columns of :meth:`to_frame` (``fault``, ``extrapolated`` as int64, the others as
        float64), copies only with ``copy`` or where the type changes."""
        cols = list(RUN_COLUMNS)
        if extras:
            cols += [c for c in EXTRA_COLUMNS if c in self.data]
        out = {}
        for c in cols:
            v = np.asarray(self.data[c])
            kind = np.int64 if c in _INTEGER_COLUMNS else np.float64
            out[c] = v.astype(kind, copy=copy)
        return out

    def save(self, path: str | os.PathLike, *, force: bool = False, extras: bool = False,
             fidelity: dict[str, Any] | None = None) -> Path:
        """Write the run atomically as CSV, Parquet or HDF5, chosen by the suffix.

        Parameters
        ----------
        path : path
            ``.csv``, ``.parquet``/``.pq`` or ``.h5``/``.hdf5``.
        force : bool
            Replace an existing file.
        extras : bool
            Also write :data:`EXTRA_COLUMNS`.
        fidelity : dict, optional
            :meth:`fidelity` of this run when the caller has it already (it is stored with the
            run; computed when not given).

        Returns
        -------
        Path
        """
        import json

        from rptcal.io.arrays import write_columns

        meta = {"meta": self.meta, "release_at": self.release_at,
                "fidelity": self.fidelity() if fidelity is None else fidelity}
        text = json.dumps(meta, default=_plain_json, allow_nan=True)
        return write_columns(self._columns(extras), path, force=force, metadata=text)

    def plot(self, **kwargs):
        """The run's figure (Fig. 10 analogue, :func:`rptcal.report.emulate_plot.plot_emulation`).

        Parameters
        ----------
        **kwargs
            Passed on (``measured_offset``, ``delivered``, ``friction_offset``, ``title``).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from rptcal.report.emulate_plot import plot_emulation

        return plot_emulation(self, **kwargs)

    @classmethod
    def read(cls, path: str | os.PathLike, **kwargs) -> Run:
        """Read a run written by :meth:`save` (any format :func:`rptcal.io.tables.read_table`
        reads).

        Parameters
        ----------
        path : path
            The run file.
        **kwargs
            ``release_at``, ``J_a``, ``friction_a``… as for the constructor (a file does not hold
            them; without ``release_at`` the release is found where τ_m1 = τ_m2 = 0 to the end).
        """
        import json

        from rptcal.io.tables import read_table, read_table_metadata

        df = read_table(path, required=RUN_COLUMNS)
        data = {c: np.asarray(df[c].to_numpy(), dtype=float) for c in df.columns
                if c in RUN_COLUMNS or c in EXTRA_COLUMNS}
        for c in _INTEGER_COLUMNS:
            if c in data:
                data[c] = data[c].astype(np.int64)
        stored: dict[str, Any] = {}
        try:
            text = read_table_metadata(path)
            stored = json.loads(text) if text else {}
        except (OSError, ValueError):
            stored = {}
        if not isinstance(stored, dict):
            stored = {}
        if "release_at" not in kwargs:
            kwargs["release_at"] = stored.get("release_at", _find_release(data)) \
                if "release_at" in stored else _find_release(data)
        if "meta" not in kwargs and isinstance(stored.get("meta"), dict):
            kwargs["meta"] = stored["meta"]
        return cls(data, **kwargs)

    # -- summary -------------------------------------------------------------------------------

    def _windows(self) -> list[tuple[float, float]]:
        if self.steady_windows is not None:
            return list(self.steady_windows)
        t = self.data["t"]
        r1, r2 = self.data["omega_ref1"], self.data["omega_ref2"]
        end = self.release_at if self.release_at is not None else t[-1] + 1.0
        change = np.flatnonzero((np.abs(np.diff(r1)) > _CONST_RTOL * np.abs(r1[1:]))
                                | (np.abs(np.diff(r2)) > _CONST_RTOL * np.abs(r2[1:]))) + 1
        starts = np.concatenate([[0], change])
        stops = np.concatenate([change, [t.size]])
        out = []
        for a, b in zip(starts, stops, strict=True):
            if b - a < 10:
                continue
            t0, t1 = float(t[a]), float(min(t[b - 1], end))
            if t1 - t0 <= 0:
                continue
            out.append((t1 - min(1.0, 0.5 * (t1 - t0)), t1))
        return out

    def steady(self) -> list[dict[str, float]]:
        """Per constant-reference segment: means over its settled window.

        Returns
        -------
        list of dict
            ``t_start``, ``t_end`` [s] and the means of ``omega_ref1/2``, ``omega1/2``
            [rad/s], ``Q`` [m³/s], ``tau_h1/2``, ``tau_r1/2``, ``tau_set1/2`` [N·m], the sensor
            torques ``tau1/2`` [N·m] when present, and the reference model's ``omega1_ref_model``,
            ``omega2_ref_model``, ``Q_ref_model``.
        """
        t = self.data["t"]
        names = ["omega_ref1", "omega_ref2", "omega1", "omega2", "Q", "tau_h1", "tau_h2",
                 "tau_r1", "tau_r2", "tau_set1", "tau_set2"]
        names += [c for c in EXTRA_COLUMNS if c in self.data]
        names += ["omega1_ref_model", "omega2_ref_model", "Q_ref_model"]
        out = []
        ordered = _nondecreasing(t)
        for t0, t1 in self._windows():
            # the reference changes at t1; on a time base in order the samples are one slice
            if ordered:
                sel = slice(*np.searchsorted(t, [t0 - 1e-12, t1 - 1e-12], side="left"))
                if sel.stop <= sel.start:
                    continue
            else:
                sel = (t >= t0 - 1e-12) & (t < t1 - 1e-12)
                if not np.any(sel):
                    continue
            row: dict[str, float] = {"t_start": float(t0), "t_end": float(t1)}
            for n in names:
                row[n] = float(np.mean(self.data[n][sel]))
            out.append(row)
        return out

    def tracking(self) -> dict[str, Any]:
        """Emulated vs hydraulic-setup reference over the whole run: RMS and largest difference.

        Returns
        -------
        dict
            ``omega1``, ``omega2`` [rad/s] and ``Q`` [m³/s], each ``{"rms", "max"}``,
            ``t_range`` [s], and with a release the same three over the speed steps before it,
            ``before_release``.
        """
        d = self.data

        def errors(sel) -> dict[str, dict[str, float]]:
            return {"omega1": _stats((d["omega1"] - d["omega1_ref_model"])[sel]),
                    "omega2": _stats((d["omega2"] - d["omega2_ref_model"])[sel]),
                    "Q": _stats((d["Q"] - d["Q_ref_model"])[sel])}

        out: dict[str, Any] = errors(slice(None))
        out["t_range"] = [float(d["t"][0]), float(d["t"][-1])]
        if self.release_at is not None:
            out["before_release"] = errors(d["t"] < self.release_at)
        return out

    def _coast(self, omega: np.ndarray, settle: float = 0.0) -> slice | None:
        t = self.data["t"]
        if self.release_at is None:
            return None
        i0 = int(np.searchsorted(t, self.release_at + settle - 1e-12))
        if i0 >= t.size - 2:
            return None
        stop = max(1.0, OMEGA_END_FRACTION * abs(omega[i0]))
        below = np.flatnonzero(np.abs(omega[i0:]) <= stop)
        i1 = i0 + int(below[0]) if below.size else t.size - 1
        return slice(i0, i1 + 1) if i1 > i0 + 1 else None

    def inertia(self) -> dict[str, Any] | None:
        """Eq. (11) on the coast-down after ``release_at``, with the hydraulic τ_fa.

        Returns
        -------
        dict or None
            Per runner ``J_seen`` (emulated drivetrain, from T0 = ``release_at``), ``J_a``
            [kg·m²], ``rel_error`` = J_seen/J_a − 1 [-]; ``J_seen_settled`` and
            ``rel_error_settled``, the same from :data:`RELEASE_SETTLE` after the release;
            ``J_seen_ref_model`` (the reference model, a check of the method) [kg·m²]; ``T0``,
            ``T`` [s], ``omega_T0``, ``omega_T`` [rad/s]. None without a release or without
            J_a and τ_fa.

        Notes
        -----
        At the release τ_m drops to zero at once, but the drive torque τ_s reaches its new value
        only at ``torque_rate_max`` and through the drive lag (and the dω/dt filter needs about
        its delay to see the new deceleration): for some 10–30 ms the emulated drivetrain gets a
        torque impulse of roughly (pre-release torque) × (ramp time/2 + lag), which the emulated
        inertia J_a turns into a speed step. ``J_seen`` includes it (its relative effect shrinks
        with the length of the coast-down); ``J_seen_settled`` starts after it and measures the
        inertia emulation alone.
        """
        if self.release_at is None or self.J_a is None or self.friction_a is None:
            return None
        t = self.data["t"]
        out: dict[str, Any] = {}
        for i in (1, 2):
            w = self.data[f"omega{i}"]
            sl = self._coast(w)
            if sl is None:
                return None
            fa = self.friction_a[i - 1]
            j_seen = _eq11(t[sl], w[sl], fa)
            sls = self._coast(w, RELEASE_SETTLE)
            j_settled = _eq11(t[sls], w[sls], fa) if sls is not None else math.nan
            wr = self.data[f"omega{i}_ref_model"]
            slr = self._coast(wr)
            j_ref = _eq11(t[slr], wr[slr], fa) if slr is not None else math.nan
            ja = float(self.J_a[i - 1])
            out[f"runner{i}"] = {
                "J_seen": j_seen, "J_a": ja,
                "rel_error": j_seen / ja - 1.0 if math.isfinite(j_seen) else math.nan,
                "J_seen_settled": j_settled,
                "rel_error_settled": j_settled / ja - 1.0 if math.isfinite(j_settled)
                else math.nan,
                "J_seen_ref_model": j_ref,
                "T0": float(t[sl][0]), "T": float(t[sl][-1]),
                "omega_T0": float(w[sl][0]), "omega_T": float(w[sl][-1]),
            }
        return out

    def timing(self) -> dict[str, Any]:
        """Wall time of the simulation per step (emulator + plant + reference model)."""
        n = len(self)
        wall = self.wall_time
        duration = float(self.data["t"][-1] - self.data["t"][0]) if n > 1 else 0.0
        per = wall / n if wall is not None and n else math.nan
        return {"steps": n, "wall_time": wall if wall is not None else math.nan,
                "seconds_per_step": per, "us_per_step": per * 1e6,
                "realtime_factor": duration / wall if wall else math.nan,
                "backend": self.backend}

    def fidelity(self) -> dict[str, Any]:
        """What the emulated drivetrain does next to the hydraulic setup
        (:mod:`rptcal.runtime.fidelity`).

        Returns
        -------
        dict
            ``plant`` (where the emulator rig came from; ``"bundle"`` hides calibration errors),
            ``estimator``, ``shaft_torque_used``; ``steps`` (per speed step overshoot [%],
            settling time [s], damping [-], emulated and ``_ref_model``, and the
            ``overshoot_gap`` [points]); ``worst_overshoot_gap`` [points]; ``noise`` (per settled
            window the speed std [rad/s] of both and the setpoint and AF-PMSM torque std [N·m]);
            ``worst_added_ripple`` (largest emulated minus hydraulic speed std) [rad/s];
            ``frequency_response`` (J_app and damping against frequency, under an excitation,
            else None).
        """
        from rptcal.runtime.fidelity import apparent_inertia, steady_noise, step_responses

        ends = [x for x in (self.release_at, self.meta.get("trip_at")) if x is not None]
        steps = step_responses(self.data, min(ends) if ends else None)
        windows = self._windows()
        exc = self.meta.get("excitation")
        if exc:
            exc = dict(exc)
            if exc.get("stop") is None:
                exc["stop"] = self.release_at if self.release_at is not None else \
                    float(self.data["t"][-1])
            # the multisine windows are not steady: keep the windows outside the excitation
            windows = [(a, b) for a, b in windows if b <= exc["start"] or a >= exc["stop"]]
        noise = steady_noise(self.data, windows)
        gaps = [abs(s["overshoot_gap"]) for s in steps if math.isfinite(s["overshoot_gap"])]
        ripple = [n[f"omega{i}_std"] - n[f"omega{i}_std_ref_model"] for n in noise
                  for i in (1, 2)]
        freq = None
        if exc and all(c in self.data for c in ("tau_h1_ref_model", "tau_m1_ref_model")):
            freq = apparent_inertia(self.data, exc)
        return {"plant": self.meta.get("plant", "bundle"),
                "estimator": self.meta.get("estimator", ""),
                "shaft_torque_used": bool(self.meta.get("shaft_torque_used", False)),
                "steps": steps, "worst_overshoot_gap": max(gaps) if gaps else math.nan,
                "noise": noise, "worst_added_ripple": max(ripple) if ripple else math.nan,
                "frequency_response": freq}

    def transient(self) -> dict[str, Any] | None:
        """What a trip or a start from standstill did (issue #16); None for other runs.

        Returns
        -------
        dict or None
            ``trip_at`` [s] (or None for a start-up), ``after`` (tracking of ω1, ω2 [rad/s] and
            Q [m³/s] from the trip, or the whole start-up, each ``{"rms", "max"}``, and
            ``Q_rms_relative``, the Q RMS over the initial |Q| [-]), ``zero_crossings`` (first
            time [s] after the trip at which Q, ω1, ω2 change sign, emulated and reference;
            None when they do not), ``end`` (means over the last second of ω1, ω2 [rad/s],
            Q [m³/s], emulated and reference), ``extrapolated_share`` (samples in the warning
            state [-]), ``tau_set_max`` (largest |τ̂*| [N·m]) and ``first_fault``.
        """
        d = self.data
        t = d["t"]
        trip = self.meta.get("trip_at")
        start_still = max(abs(float(d["omega1"][0])), abs(float(d["omega2"][0]))) < 1.0
        if trip is None and not start_still:
            return None
        k0 = 0 if trip is None else int(np.searchsorted(t, float(trip) - 1e-12))
        sel = slice(k0, None)
        after: dict[str, Any] = {
            "omega1": _stats((d["omega1"] - d["omega1_ref_model"])[sel]),
            "omega2": _stats((d["omega2"] - d["omega2_ref_model"])[sel]),
            "Q": _stats((d["Q"] - d["Q_ref_model"])[sel])}
        q0 = abs(float(d["Q_ref_model"][k0]))
        after["Q_rms_relative"] = after["Q"]["rms"] / q0 if q0 > 0.0 else math.nan

        def crossing(col: str) -> float | None:
            # the first sign change after the first non-zero sample (a start from exactly 0 is
            # not a crossing)
            v = np.sign(d[col][k0:])
            nz = np.flatnonzero(v != 0.0)
            if not nz.size:
                return None
            hit = np.flatnonzero(v[nz] != v[nz[0]])
            return float(t[k0 + nz[hit[0]]]) if hit.size else None

        names = ("Q", "omega1", "omega2")
        last = t >= t[-1] - 1.0
        fault = self.first_fault()
        extra = d.get("extrapolated")
        return {
            "trip_at": None if trip is None else float(trip),
            "after": after,
            "zero_crossings": {**{n: crossing(n) for n in names},
                               **{f"{n}_ref_model": crossing(f"{n}_ref_model") for n in names}},
            "end": {**{n: float(np.mean(d[n][last])) for n in names},
                    **{f"{n}_ref_model": float(np.mean(d[f"{n}_ref_model"][last])) for n in names}},
            "extrapolated_share": None if extra is None else float(np.mean(np.asarray(extra) != 0)),
            "tau_set_max": float(max(np.max(np.abs(d["tau_set1"])), np.max(np.abs(d["tau_set2"])))),
            "first_fault": None if fault is None else {"t": fault[0], "code": fault[1]},
        }

    def summary(self, fidelity: dict[str, Any] | None = None) -> dict[str, Any]:
        """The ``--json`` summary of ``rptcal emulate``: ``steady, tracking, inertia, fidelity,
        timing`` and, for a trip or a start from standstill, ``transient``.

        Parameters
        ----------
        fidelity : dict, optional
            :meth:`fidelity` of this run when the caller has it already (computed when not
            given).
        """
        out = {"steady": self.steady(), "tracking": self.tracking(), "inertia": self.inertia(),
               "fidelity": self.fidelity() if fidelity is None else fidelity,
               "timing": self.timing()}
        tr = self.transient()
        if tr is not None:
            out["transient"] = tr
        return out

    def first_fault(self) -> tuple[float, int] | None:
        """Time and code of the first faulted sample, or None if the emulator never tripped."""
        faults = self.data["fault"]
        first = np.flatnonzero(faults != 0)
        if not first.size:
            return None
        return float(self.data["t"][first[0]]), int(faults[first[0]])


def _nondecreasing(t: np.ndarray) -> bool:
    """Whether the time base is in order (then a window of it is one slice)."""
    return bool(t.size < 2 or np.all(t[1:] >= t[:-1]))


def _plain_json(value):
    """JSON for numpy scalars and arrays in the run's metadata."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _find_release(data: dict[str, np.ndarray]) -> float | None:
    """The first time after which both AF-PMSM torques are exactly zero to the end, if any."""
    nz = np.flatnonzero((data["tau_m1"] != 0.0) | (data["tau_m2"] != 0.0))
    if nz.size == 0 or nz[-1] >= data["t"].size - 2:
        return None
    return float(data["t"][nz[-1] + 1])
