"""Scenario files of ``rptcal emulate`` (SPEC §6): a closed-loop test case in TOML.

::

    description = "pump mode, Fig. 9a"   # optional free text
    mode = "pump"                 # "pump" or "turbine"
    fallhead = 5.0                # Δh [m]
    duration = 20.0               # [s]
    dt = 0.001                    # sample time of the emulator and the models [s]
    release_at = 15.0             # optional: τ_m and τ_h are zero from here on (coast-down) [s]
    trip_at = 12.0                # optional: τ_m is zero from here on, the water keeps acting
                                  # (pump trip, load rejection) [s]
    interp = "step"               # default of the profile points: "step" or "ramp"

    [[profile]]                   # speed references of the AF-PMSMs, the first point at t = 0
    t = 0.0                       # [s]
    omega1 = 120.0                # [rad/s]
    omega2 = 114.0                # [rad/s]

    [[profile]]
    t = 3.0
    omega1 = 105.0
    omega2 = 100.0
    interp = "ramp"               # how the reference gets to this point: "step" jumps at t,
                                  # "ramp" runs linearly from the previous point

    [pmsm1]                       # AF-PMSM 1 in speed control (PI, clamping anti-windup)
    kp = 10.0                     # [N·m·s/rad]
    ki = 100.0                    # [N·m/rad]
    torque_max = 200.0            # [N·m]

    [pmsm2]
    kp = 20.0
    ki = 200.0
    torque_max = 200.0

    [plant]                       # optional; every key optional
    encoder_ppr = 1024            # encoder pulses per revolution (quadrature), 0: exact speed
    drive_lag = 0.003             # torque lag of the emulating drives [s] (a bundle plant only)
    derivative_filter = 0.02      # time constant of the emulator's dω/dt filter [s]
    lambda_fault_time = 0.5       # time outside the stability limits before the emulator trips [s]
    fault_ramp_time = 0.5         # time to ramp torque_max to zero after a trip [s]

    [emulator]                    # optional: how the emulator forms eq. (9)'s inertia term
    estimator = "observer"        # "observer" (load observer, model following) or "derivative"
    observer_bandwidth = 16.0     # [Hz] (default: 16 with the shaft torque, 12 without)
    use_shaft_torque = true       # use the torque sensors (needs the bundle's inertia split)
    prediction = true             # predict the load over the drive lag
    encoder_ppr = 1024            # the encoder the observer assumes (default: plant.encoder_ppr,
                                  # or 1024 with exact speeds)
    shaft_noise = 0.2             # torque-sensor noise the observer assumes [N·m]
    drive_lag = 0.004             # drive lag the observer assumes (default: the bundle's) [s]

    [excitation]                  # optional: a multisine or chirp for the frequency response
    signal = "multisine"          # "multisine" (log-spaced lines, Schroeder phases) or "chirp"
    target = "torque"             # added to the AF-PMSM torques, or "speed": to the references
    amplitude = 5.0               # per line (multisine) or of the sweep [N·m or rad/s]
    f_min = 0.1                   # [Hz]
    f_max = 5.0                   # [Hz]
    lines = 12                    # multisine lines (log-spaced between f_min and f_max)
    start = 2.0                   # [s]
    stop = 42.0                   # [s] (default: the release, or the end of the run)

Unknown keys are an error that suggests the closest known key; every value is checked against its
range; every error is one line naming the file and the key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rptcal.conventions import MODES
from rptcal.errors import ConfigError
from rptcal.io.config import (
    boolean,
    choice,
    number,
    read_toml,
    reject_unknown,
    require,
    string,
    table,
    whole,
)
from rptcal.runtime.emulator import EmulatorOptions
from rptcal.runtime.plant_params import SpeedController

__all__ = ["ProfilePoint", "PlantOptions", "EmulatorSettings", "Excitation", "Scenario",
           "load_scenario", "INTERPS"]

INTERPS = ("step", "ramp")
ESTIMATORS = ("observer", "derivative")
_TOP_KEYS = ("mode", "fallhead", "duration", "dt", "release_at", "trip_at", "interp", "profile",
             "pmsm1", "pmsm2", "plant", "emulator", "excitation", "description")
_POINT_KEYS = ("t", "omega1", "omega2", "interp")
_PMSM_KEYS = ("kp", "ki", "torque_max")
_PLANT_KEYS = ("encoder_ppr", "drive_lag", "derivative_filter", "lambda_fault_time",
               "fault_ramp_time")
_EMULATOR_KEYS = ("estimator", "observer_bandwidth", "use_shaft_torque", "prediction",
                  "encoder_ppr", "shaft_noise", "drive_lag")
_EXCITATION_KEYS = ("signal", "target", "amplitude", "f_min", "f_max", "lines", "start", "stop")
SIGNALS = ("multisine", "chirp")
TARGETS = ("torque", "speed")
#: Largest number of steps of a scenario (duration/dt).
MAX_STEPS = 20_000_000
#: Longest constant-reference window averaged for the steady values [s].
STEADY_WINDOW = 1.0


@dataclass(frozen=True)
class ProfilePoint:
    """One point of the speed reference.

    Parameters
    ----------
    t : float
        Time [s].
    omega1, omega2 : float
        Speed references [rad/s].
    interp : {"step", "ramp"}
        How the reference reaches this point from the previous one.
    """

    t: float
    omega1: float
    omega2: float
    interp: str = "step"


@dataclass(frozen=True)
class PlantOptions:
    """Options of the closed-loop models and of the emulator (SPEC §6 ``[plant]``).

    Parameters
    ----------
    encoder_ppr : int
        Encoder pulses per revolution (4 counts each), 0 for exact speeds [-].
    drive_lag : float
        Torque lag of the emulating drives [s].
    derivative_filter : float
        Time constant of the emulator's dω/dt filter [s].
    lambda_fault_time : float
        Time outside the stability limits before the emulator trips [s].
    fault_ramp_time : float
        Time to ramp ``torque_max`` to zero after a trip [s].
    """

    encoder_ppr: int = 0
    drive_lag: float = 3e-3
    derivative_filter: float = 0.02
    lambda_fault_time: float = 0.5
    fault_ramp_time: float = 0.5


@dataclass(frozen=True)
class EmulatorSettings:
    """The ``[emulator]`` table: how the emulator estimates eq. (9)'s inertia term.

    Parameters
    ----------
    estimator : {"observer", "derivative"}
        Load observer with the model-following eq. (9), or the filtered dω/dt.
    observer_bandwidth : float or None
        [Hz] (None: 16 Hz with the shaft torque, 12 Hz from the encoder alone).
    use_shaft_torque : bool
        Use the torque sensors.
    prediction : bool
        Predict the load over the drive's lag.
    encoder_ppr : int or None
        The encoder the observer assumes (None: the plant's, or 1024 with exact speeds).
    shaft_noise : float
        Torque-sensor noise the observer assumes [N·m].
    drive_lag : float or None
        Drive lag the observer assumes (None: the bundle's identified lag) [s].
    """

    estimator: str = "observer"
    observer_bandwidth: float | None = None
    use_shaft_torque: bool = True
    prediction: bool = True
    encoder_ppr: int | None = None
    shaft_noise: float = 0.2
    drive_lag: float | None = None


@dataclass(frozen=True)
class Excitation:
    """The ``[excitation]`` table: a broadband test signal for the frequency response.

    Parameters
    ----------
    signal : {"multisine", "chirp"}
        Log-spaced sines with Schroeder phases, or a logarithmic sweep.
    target : {"torque", "speed"}
        Added to both AF-PMSM torques (both setups) [N·m], or to the speed references [rad/s].
    amplitude : float
        Amplitude of each line or of the sweep [N·m or rad/s].
    f_min, f_max : float
        Frequency band [Hz].
    lines : int
        Multisine lines.
    start, stop : float
        Time window; ``stop`` None: the release or the end [s].
    """

    signal: str = "multisine"
    target: str = "torque"
    amplitude: float = 5.0
    f_min: float = 0.1
    f_max: float = 5.0
    lines: int = 12
    start: float = 0.0
    stop: float | None = None

    def frequencies(self) -> np.ndarray:
        """The multisine's line frequencies [Hz]: log-spaced in [f_min, f_max], each rounded to a
        harmonic of f_min, so that the signal repeats every 1/f_min and a DFT over whole periods
        is leakage-free (coinciding lines merge)."""
        f = np.geomspace(self.f_min, self.f_max, int(self.lines))
        k = np.unique(np.maximum(1, np.round(f / self.f_min)))
        return k * self.f_min

    def signal_at(self, t: np.ndarray, end: float) -> np.ndarray:
        """The excitation at times ``t`` (zero outside [start, stop)) [N·m or rad/s]."""
        stop = self.stop if self.stop is not None else end
        out = np.zeros_like(t, dtype=float)
        sel = (t >= self.start) & (t < stop)
        tau = t[sel] - self.start
        window = stop - self.start
        if self.signal == "multisine":
            f = self.frequencies()
            n = f.size
            phases = -np.pi * np.arange(1, n + 1) * np.arange(n) / n       # Schroeder
            out[sel] = self.amplitude * np.sin(2 * np.pi * f[:, None] * tau[None, :]
                                               + phases[:, None]).sum(axis=0)
        else:
            rate = np.log(self.f_max / self.f_min) / window
            phase = 2 * np.pi * self.f_min * (np.exp(rate * tau) - 1.0) / rate
            out[sel] = self.amplitude * np.sin(phase)
        return out


@dataclass(frozen=True)
class Scenario:
    """A closed-loop test case (see the module documentation).

    Attributes
    ----------
    mode : str
        ``pump`` or ``turbine``.
    fallhead : float
        Δh [m].
    duration : float
        [s].
    dt : float
        Sample time [s].
    profile : tuple of ProfilePoint
        The speed references.
    pmsm : (SpeedController, SpeedController)
        The AF-PMSM controllers.
    release_at : float or None
        Start of the coast-down [s].
    trip_at : float or None
        From here on the AF-PMSM torques are zero and the water keeps acting [s].
    plant : PlantOptions
        Model and emulator options.
    description : str
        Free text.
    source : str
        The file it came from (for messages).
    """

    mode: str
    fallhead: float
    duration: float
    dt: float
    profile: tuple[ProfilePoint, ...]
    pmsm: tuple[SpeedController, SpeedController]
    release_at: float | None = None
    plant: PlantOptions = field(default_factory=PlantOptions)
    description: str = ""
    source: str = "<scenario>"
    emulator: EmulatorSettings = field(default_factory=EmulatorSettings)
    excitation: Excitation | None = None
    trip_at: float | None = None

    @property
    def n_steps(self) -> int:
        """Number of samples, ``round(duration/dt) + 1`` (t = 0 … duration)."""
        return int(round(self.duration / self.dt)) + 1

    def time(self) -> np.ndarray:
        """The sample times [s]."""
        return np.arange(self.n_steps) * self.dt

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Speed references at times ``t`` [s] → (ω1_ref, ω2_ref) [rad/s]."""
        t = np.asarray(t, dtype=float)
        out = []
        for name in ("omega1", "omega2"):
            w = np.full(t.shape, getattr(self.profile[0], name))
            for prev, pt in zip(self.profile[:-1], self.profile[1:], strict=True):
                a, b = getattr(prev, name), getattr(pt, name)
                if pt.interp == "ramp":
                    sel = (t >= prev.t) & (t < pt.t)
                    w[sel] = a + (b - a) * (t[sel] - prev.t) / (pt.t - prev.t)
                w[t >= pt.t] = b
            out.append(w)
        return out[0], out[1]

    def constant_segments(self) -> list[tuple[float, float]]:
        """Intervals with a constant reference (before the release), as (start, end) [s]."""
        end_all = min(x for x in (self.release_at, self.trip_at, self.duration) if x is not None)
        segs = []
        pts = self.profile
        for i, pt in enumerate(pts):
            start = pt.t
            if i + 1 < len(pts):
                if pts[i + 1].interp == "ramp":
                    continue                   # the reference ramps towards the next point
                end = pts[i + 1].t
            else:
                end = self.duration
            end = min(end, end_all)
            if end > start:
                segs.append((start, end))
        return segs

    def steady_windows(self) -> list[tuple[float, float]]:
        """The settled part of each constant segment: its last ``min(1 s, half its length)``."""
        out = []
        for start, end in self.constant_segments():
            length = end - start
            if length < 10 * self.dt:
                continue
            out.append((end - min(STEADY_WINDOW, 0.5 * length), end))
        return out

    def emulator_options(self, plant_ppr: int | None = None) -> EmulatorOptions:
        """The emulator's runtime options of this scenario.

        Parameters
        ----------
        plant_ppr : int, optional
            The plant's encoder (pulses per revolution; 0: exact speeds), the default of the
            encoder the observer assumes.
        """
        p = self.plant
        e = self.emulator
        ppr = e.encoder_ppr
        if ppr is None:
            ppr = plant_ppr if plant_ppr is not None else p.encoder_ppr
            ppr = ppr or 1024
        return EmulatorOptions(dt=self.dt, derivative_filter=p.derivative_filter,
                               lambda_fault_time=p.lambda_fault_time,
                               fault_ramp_time=p.fault_ramp_time, estimator=e.estimator,
                               observer_bandwidth=e.observer_bandwidth, encoder_ppr=int(ppr),
                               shaft_noise=e.shaft_noise, drive_lag=e.drive_lag,
                               prediction=e.prediction, use_shaft_torque=e.use_shaft_torque)

    def excitation_signals(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per sample: (torque added to both AF-PMSMs [N·m], speed added to the references
        [rad/s]); zeros without an ``[excitation]``."""
        zero = np.zeros_like(t, dtype=float)
        if self.excitation is None:
            return zero, zero.copy()
        end = self.release_at if self.release_at is not None else self.duration
        x = self.excitation.signal_at(t, end)
        return (x, zero) if self.excitation.target == "torque" else (zero, x)

    def check_rig(self, rig) -> None:
        """Check the profile against the rig's limits (``omega_max``).

        Raises
        ------
        ConfigError
            A reference speed above ``omega_max``, naming the point.
        """
        wmax = float(rig.limits.omega_max)
        for i, pt in enumerate(self.profile, start=1):
            for name in ("omega1", "omega2"):
                v = getattr(pt, name)
                if abs(v) > wmax:
                    raise ConfigError(f"{self.source}: 'profile[{i}].{name}' = {v:g} rad/s exceeds "
                                      f"the rig's omega_max = {wmax:g} rad/s")

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain values (JSON), in the file's layout."""
        d: dict[str, Any] = {"mode": self.mode, "fallhead": self.fallhead,
                             "duration": self.duration, "dt": self.dt}
        if self.release_at is not None:
            d["release_at"] = self.release_at
        if self.trip_at is not None:
            d["trip_at"] = self.trip_at
        d["profile"] = [{"t": p.t, "omega1": p.omega1, "omega2": p.omega2, "interp": p.interp}
                        for p in self.profile]
        for i, c in enumerate(self.pmsm, start=1):
            d[f"pmsm{i}"] = {"kp": c.kp, "ki": c.ki, "torque_max": c.torque_max}
        d["plant"] = dict(self.plant.__dict__)
        d["emulator"] = {k: v for k, v in self.emulator.__dict__.items() if v is not None}
        if self.excitation is not None:
            d["excitation"] = {k: v for k, v in self.excitation.__dict__.items()
                               if v is not None}
        if self.description:
            d["description"] = self.description
        return d


# --- reading ---------------------------------------------------------------------------------------

def _before_end(w: str, key: str, value: Any, duration: float) -> float | None:
    """An optional time inside the run and before its end [s] (``release_at``, ``trip_at``)."""
    if value is None:
        return None
    x = number(w, key, value, 0.0, duration, "s", lo_open=True)
    if x >= duration:
        raise ConfigError(f"{w}: '{key}' = {x:g} s must be before the end of the run "
                          f"(duration = {duration:g} s)")
    return x


def scenario_from_dict(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build and check a scenario from parsed TOML (see the module documentation).

    Parameters
    ----------
    data : mapping
        The parsed file.
    source : str
        File name for the messages.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        Unknown key (with a suggestion), missing key, wrong type, value out of range, profile
        times not increasing; one line naming the file and the key (:mod:`rptcal.io.config`).
    """
    w = source
    reject_unknown(w, "", data.keys(), _TOP_KEYS)
    mode = choice(w, "mode", require(w, data, "mode"), MODES, alternatives=True)
    fallhead = number(w, "fallhead", require(w, data, "fallhead"), 0.0, 1000.0, "m",
                      lo_open=True)
    duration = number(w, "duration", require(w, data, "duration"), 0.0, 1e5, "s", lo_open=True)
    dt = number(w, "dt", data.get("dt", 1e-3), 1e-6, 0.1, "s")
    if duration / dt > MAX_STEPS:
        raise ConfigError(f"{w}: 'duration'/'dt' = {duration / dt:.3g} steps, more than "
                          f"{MAX_STEPS:d}")
    release = _before_end(w, "release_at", data.get("release_at"), duration)
    trip = _before_end(w, "trip_at", data.get("trip_at"), duration)
    if trip is not None and release is not None and trip >= release:
        raise ConfigError(f"{w}: 'trip_at' = {trip:g} s must be before 'release_at' = "
                          f"{release:g} s (the release already zeroes τ_m)")
    default_interp = choice(w, "interp", data.get("interp", "step"), INTERPS, alternatives=True)
    raw = require(w, data, "profile")
    if isinstance(raw, Mapping) or not isinstance(raw, list) or not raw:
        raise ConfigError(f"{w}: 'profile' must be one or more [[profile]] tables with t, "
                          "omega1, omega2")
    points = []
    for i, item in enumerate(raw, start=1):
        key = f"profile[{i}]"
        item = table(w, key, item)
        reject_unknown(w, key, item.keys(), _POINT_KEYS)
        t = number(w, f"{key}.t", require(w, item, "t", key), 0.0, duration, "s")
        # signed (SPEC §7.1): a profile may start at standstill or run in reverse rotation
        w1 = number(w, f"{key}.omega1", require(w, item, "omega1", key), -1e4, 1e4, "rad/s")
        w2 = number(w, f"{key}.omega2", require(w, item, "omega2", key), -1e4, 1e4, "rad/s")
        interp = choice(w, f"{key}.interp", item.get("interp", default_interp), INTERPS,
                        alternatives=True)
        if i == 1 and t != 0.0:
            raise ConfigError(f"{w}: '{key}.t' = {t:g} s: the first profile point must be at "
                              "t = 0")
        if points and not t > points[-1].t:
            raise ConfigError(f"{w}: '{key}.t' = {t:g} s must be after the previous point "
                              f"(t = {points[-1].t:g} s)")
        points.append(ProfilePoint(t, w1, w2, interp))
    ctrl = []
    for name in ("pmsm1", "pmsm2"):
        pmsm = table(w, name, require(w, data, name))
        reject_unknown(w, name, pmsm.keys(), _PMSM_KEYS)
        kp = number(w, f"{name}.kp", require(w, pmsm, "kp", name), 0.0, 1e5, "N·m·s/rad")
        ki = number(w, f"{name}.ki", require(w, pmsm, "ki", name), 0.0, 1e7, "N·m/rad")
        tmax = number(w, f"{name}.torque_max", require(w, pmsm, "torque_max", name), 0.0, 1e5,
                      "N·m", lo_open=True)
        ctrl.append(SpeedController(kp, ki, tmax))
    plant = _plant_options(w, table(w, "plant", data.get("plant", {})))
    description = string(w, "description", data.get("description", ""))
    emulator = _emulator_settings(w, table(w, "emulator", data.get("emulator", {})), dt)
    excitation = None
    if "excitation" in data:
        end = release if release is not None else duration
        excitation = _excitation(w, table(w, "excitation", data["excitation"]), end, dt)
    return Scenario(mode=mode, fallhead=fallhead, duration=duration, dt=dt,
                    profile=tuple(points), pmsm=(ctrl[0], ctrl[1]), release_at=release,
                    plant=plant, description=description, source=source, emulator=emulator,
                    excitation=excitation, trip_at=trip)


def _plant_options(w: str, raw: Mapping) -> PlantOptions:
    reject_unknown(w, "plant", raw.keys(), _PLANT_KEYS)
    d = PlantOptions()
    return PlantOptions(
        encoder_ppr=whole(w, "plant.encoder_ppr", raw.get("encoder_ppr", d.encoder_ppr), 0,
                          10**7, note="0: no quantisation"),
        drive_lag=number(w, "plant.drive_lag", raw.get("drive_lag", d.drive_lag), 0.0, 1.0, "s"),
        derivative_filter=number(w, "plant.derivative_filter",
                                 raw.get("derivative_filter", d.derivative_filter), 0.0, 1.0, "s"),
        lambda_fault_time=number(w, "plant.lambda_fault_time",
                                 raw.get("lambda_fault_time", d.lambda_fault_time), 0.0, 1e5, "s"),
        fault_ramp_time=number(w, "plant.fault_ramp_time",
                               raw.get("fault_ramp_time", d.fault_ramp_time), 0.0, 1e3, "s"),
    )


def _emulator_settings(w: str, raw: Mapping, dt: float) -> EmulatorSettings:
    reject_unknown(w, "emulator", raw.keys(), _EMULATOR_KEYS)
    d = EmulatorSettings()
    ppr = raw.get("encoder_ppr")
    lag = raw.get("drive_lag")
    return EmulatorSettings(
        estimator=choice(w, "emulator.estimator", raw.get("estimator", d.estimator), ESTIMATORS),
        observer_bandwidth=None if raw.get("observer_bandwidth") is None else
        number(w, "emulator.observer_bandwidth", raw["observer_bandwidth"], 0.0, 0.25 / dt, "Hz",
               lo_open=True),
        use_shaft_torque=boolean(w, "emulator.use_shaft_torque",
                                 raw.get("use_shaft_torque", d.use_shaft_torque)),
        prediction=boolean(w, "emulator.prediction", raw.get("prediction", d.prediction)),
        encoder_ppr=None if ppr is None else whole(w, "emulator.encoder_ppr", ppr, 1, 10**7),
        shaft_noise=number(w, "emulator.shaft_noise", raw.get("shaft_noise", d.shaft_noise),
                           0.0, 1e3, "N·m", lo_open=True),
        drive_lag=None if lag is None else number(w, "emulator.drive_lag", lag, 0.0, 1.0, "s"),
    )


def _excitation(w: str, raw: Mapping, end: float, dt: float) -> Excitation:
    reject_unknown(w, "excitation", raw.keys(), _EXCITATION_KEYS)
    d = Excitation()
    signal = choice(w, "excitation.signal", raw.get("signal", d.signal), SIGNALS)
    target = choice(w, "excitation.target", raw.get("target", d.target), TARGETS)
    amp = number(w, "excitation.amplitude", raw.get("amplitude", d.amplitude), 0.0, 1e4,
                 "N·m or rad/s", lo_open=True)
    nyq = 0.5 / dt
    f_min = number(w, "excitation.f_min", raw.get("f_min", d.f_min), 0.0, nyq, "Hz",
                   lo_open=True)
    f_max = number(w, "excitation.f_max", raw.get("f_max", d.f_max), 0.0, nyq, "Hz",
                   lo_open=True)
    if not f_max > f_min:
        raise ConfigError(f"{w}: 'excitation.f_max' = {f_max:g} Hz must be above 'f_min' = "
                          f"{f_min:g} Hz")
    lines = whole(w, "excitation.lines", raw.get("lines", d.lines), 1, 1000)
    start = number(w, "excitation.start", raw.get("start", d.start), 0.0, end, "s")
    stop = raw.get("stop")
    if stop is not None:
        stop = number(w, "excitation.stop", stop, 0.0, end, "s")
    window = (stop if stop is not None else end) - start
    if not window * f_min >= 1.0:
        raise ConfigError(f"{w}: the excitation window ({window:g} s from 'excitation.start' to "
                          f"its stop) must hold at least one period of f_min = {f_min:g} Hz")
    return Excitation(signal=signal, target=target, amplitude=amp, f_min=f_min, f_max=f_max,
                      lines=lines, start=start, stop=stop)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read a scenario file (TOML, see the module documentation).

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        Missing or unreadable file, TOML syntax error (with the line and column), or an invalid
        scenario.
    """
    name, data = read_toml(path, "a scenario file")
    return scenario_from_dict(data, source=name)
