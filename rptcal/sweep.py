"""Scenario sweeps (SPEC §7.3): a grid or a Monte-Carlo set of closed-loop emulations.

A sweep file (TOML, see ``docs/formats.md``)::

    bundle = "../build/bundles/calib-v0003.h5"   # relative to the sweep file, or absolute
    scenario = "scenarios/pump.toml"             # or a list: one more grid dimension
    plant = "../datasets/plant.toml"             # optional: the emulator rig (emulate --plant)

    [grid]                                       # scenario keys, dotted for tables
    "pmsm1.kp" = [5.0, 10.0, 20.0]
    "pmsm1.ki" = [100.0, 200.0]
    fallhead = [4.0, 5.0]

    [monte_carlo]                                # the bundle's parameters from their uncertainties
    n = 200
    seed = 1
    dtc_residual = 1.0                           # DTC bias, in units of calibrated_rmse [-]
    [monte_carlo.std]                            # optional overrides of the bundle's uncertainties
    J_a = 0.005                                  # [kg·m²], one value or [runner1, runner2]

Runs are the cartesian product scenario × grid × Monte-Carlo draw (the draw innermost, the last
grid key fastest); every grid point gets the same draws. A draw changes only the emulator's
parameters (:class:`rptcal.runtime.emulator.EmulatorParams`: J_a, J_b, τ_fa's α and β, a bias of
the DTC table); the plant (a plant file, else the bundle's nominal rig) and the hydraulic setup
the emulation must follow (the plant file's, else the bundle's nominal J_a, τ_fa) stay the truth.

One row per run (:func:`run_one`): ``run`` (the index), the inputs (``scenario`` when there are
several, one column per grid key, ``mc.draw`` and ``mc.runnerN.J_a`` …), ``status`` (``"ok"`` or
``"failed"``), ``error`` (one line, empty when ok) and every numeric measure of ``rptcal emulate
--json`` flattened with dots and 1-based list indices (``tracking.before_release.omega1.rms``,
``inertia.runner1.J_seen``, ``fidelity.steps[1].overshoot_gap``, ``timing.us_per_step``), plus
``fault.t`` [s] and ``fault.code`` of the first fault. Runs go to a local process pool
(:class:`concurrent.futures.ProcessPoolExecutor`) or to a Dask distributed cluster; the rows are
the same either way (only the ``timing.*`` wall times differ) and in run order.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import itertools
import math
import numbers
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.errors import ConfigError, InputError, RptcalError

__all__ = ["SWEEP_KEYS", "MC_KEYS", "MC_PARAMETERS", "Sweep", "load_sweep", "sweep_from_dict",
           "scenario_keys", "check_bundle", "run_specs", "run_one", "run_sweep", "rows_frame",
           "flatten_summary", "INPUT_PREFIX"]

#: Keys of a sweep file.
SWEEP_KEYS = ("bundle", "scenario", "plant", "description", "grid", "monte_carlo")
#: Keys of its ``[monte_carlo]`` table.
MC_KEYS = ("n", "seed", "std", "dtc_residual")
#: The drawn parameters (keys of ``[monte_carlo.std]``) and their bundle attributes.
MC_PARAMETERS = {"J_a": ("/inertia/hydraulic/runner{i}", "J", "J_std", "kg·m²"),
                 "J_b": ("/inertia/emulator/runner{i}", "J", "J_std", "kg·m²"),
                 "alpha": ("/friction/hydraulic/runner{i}", "alpha", "alpha_std", "N·m·s"),
                 "beta": ("/friction/hydraulic/runner{i}", "beta", "beta_std", "N·m")}
#: Prefix of the Monte-Carlo input columns.
INPUT_PREFIX = "mc."
#: Largest number of runs of one sweep.
MAX_RUNS = 1_000_000
_PROFILE_KEY = re.compile(r"^profile\[(\d+)\]\.(\w+)$")


# --- the sweep file ------------------------------------------------------------------------------

def scenario_keys(n_profile: int = 0) -> tuple[str, ...]:
    """The scenario keys a ``[grid]`` may vary, dotted for tables.

    Parameters
    ----------
    n_profile : int
        Number of ``[[profile]]`` points of the scenario: ``profile[N].omega1`` etc. for
        N = 1 … n_profile are keys too.

    Returns
    -------
    tuple of str
    """
    from rptcal.runtime.plant import SpeedController
    from rptcal.runtime.scenario import EmulatorSettings, Excitation, PlantOptions

    keys = ["mode", "fallhead", "duration", "dt", "release_at", "interp"]
    for table, cls in (("pmsm1", SpeedController), ("pmsm2", SpeedController),
                       ("plant", PlantOptions), ("emulator", EmulatorSettings),
                       ("excitation", Excitation)):
        keys += [f"{table}.{f.name}" for f in dataclasses.fields(cls)]
    for i in range(1, n_profile + 1):
        keys += [f"profile[{i}].{k}" for k in ("t", "omega1", "omega2", "interp")]
    return tuple(keys)


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file (see the module documentation).

    Attributes
    ----------
    source : str
        The sweep file (for messages).
    bundle : str
        Absolute path of the bundle.
    scenarios : tuple of str
        Absolute paths of the scenario files.
    plant : str or None
        Absolute path of the plant file.
    grid : dict
        ``{key: [values]}`` in file order.
    mc_n : int
        Monte-Carlo draws (0: none).
    mc_seed : int
        Seed of the draws.
    mc_std : dict
        ``{parameter: (std1, std2)}`` overrides of the bundle's uncertainties.
    dtc_residual : float
        Scale of the DTC bias draw, in units of each drive's ``calibrated_rmse`` [-].
    description : str
        Free text.
    scenario_data : dict
        ``{scenario path: parsed TOML}``.
    """

    source: str
    bundle: str
    scenarios: tuple[str, ...]
    plant: str | None = None
    grid: dict[str, list[Any]] = field(default_factory=dict)
    mc_n: int = 0
    mc_seed: int = 0
    mc_std: dict[str, tuple[float, float]] = field(default_factory=dict)
    dtc_residual: float = 0.0
    description: str = ""
    scenario_data: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def n_points(self) -> int:
        """Number of grid points (1 without a grid)."""
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @property
    def n_runs(self) -> int:
        """Number of runs: scenarios × grid points × draws."""
        return len(self.scenarios) * self.n_points * max(self.mc_n, 1)

    @property
    def inputs(self) -> list[str]:
        """Every file the sweep reads."""
        return [self.source, self.bundle, *self.scenarios] + ([self.plant] if self.plant else [])


def _unknown(where: str, table: str, keys, allowed) -> None:
    for key in keys:
        if key in allowed:
            continue
        path = f"{table}.{key}" if table else str(key)
        close = difflib.get_close_matches(str(key), allowed, n=1)
        hint = (f" (did you mean '{table + '.' if table else ''}{close[0]}'?)" if close
                else " (known keys: " + ", ".join(allowed) + ")")
        raise ConfigError(f"{where}: unknown key '{path}'{hint}")


def _path(where: str, key: str, value: Any, base: Path, what: str) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: '{key}' must be a file path (a string), got {value!r}")
    p = Path(value).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise ConfigError(f"{where}: '{key}' = {value!r}: {what} {p} not found")
    if p.is_dir():
        raise ConfigError(f"{where}: '{key}' = {value!r}: {p} is a folder, expected {what}")
    return str(p.resolve())


def _read_toml(path: str, what: str) -> dict[str, Any]:
    from rptcal.io.textfile import read_toml

    return read_toml(path, what)[1]


def _whole(where: str, key: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not lo <= value <= hi:
        raise ConfigError(f"{where}: '{key}' must be a whole number in [{lo}, {hi}], got {value!r}")
    return int(value)


def _std_pair(where: str, key: str, value: Any, unit: str) -> tuple[float, float]:
    vals = value if isinstance(value, list) else [value, value]
    if len(vals) != 2:
        raise ConfigError(f"{where}: '{key}' must be one number or [runner1, runner2], got "
                          f"{value!r}")
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ConfigError(f"{where}: '{key}' must be a number [{unit}], got {v!r}")
        if v < 0:
            raise ConfigError(f"{where}: '{key}' = {v!r} is a negative uncertainty (a standard "
                              f"deviation must be ≥ 0 {unit})")
        out.append(float(v))
    return out[0], out[1]


def _set_key(data: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted scenario key in parsed scenario TOML (tables made when absent)."""
    m = _PROFILE_KEY.match(key)
    if m:
        data["profile"][int(m.group(1)) - 1][m.group(2)] = value
    elif "." in key:
        table, name = key.split(".", 1)
        data.setdefault(table, {})[name] = value
    else:
        data[key] = value


def _grid(where: str, raw: Any, scenario_data: Mapping[str, Mapping[str, Any]]) -> dict:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: 'grid' must be a table [grid] of scenario keys and lists")
    if not raw:
        raise ConfigError(f"{where}: [grid] is empty (give scenario keys with lists of values, "
                          "e.g. \"pmsm1.kp\" = [5.0, 10.0])")
    n_profile = min(len(d.get("profile", [])) if isinstance(d.get("profile"), list) else 0
                    for d in scenario_data.values())
    known = scenario_keys(n_profile)
    grid: dict[str, list[Any]] = {}
    for key, values in raw.items():
        if isinstance(values, Mapping):
            # "pmsm1.kp" written unquoted parses as a table pmsm1 = {kp = [...]}
            items = {f"{key}.{k}": v for k, v in values.items()}
        else:
            items = {key: values}
        for k, v in items.items():
            if k not in known:
                close = difflib.get_close_matches(k, known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ConfigError(f"{where}: [grid] '{k}' is not a scenario key{hint}")
            if not isinstance(v, list):
                raise ConfigError(f"{where}: [grid] '{k}' must be a list of values, got {v!r}")
            if not v:
                raise ConfigError(f"{where}: [grid] '{k}' is an empty list (give one or more "
                                  "values)")
            kinds = {"number" if isinstance(x, numbers.Real) and not isinstance(x, bool)
                     else type(x).__name__ for x in v}
            if len(kinds) > 1 or kinds & {"list", "dict"}:
                raise ConfigError(f"{where}: [grid] '{k}' must be a list of numbers, strings "
                                  f"or booleans of one kind, got {v!r}")
            if len(set(map(repr, v))) != len(v):
                raise ConfigError(f"{where}: [grid] '{k}' lists a value twice: {v!r}")
            grid[k] = list(v)
    return grid


def sweep_from_dict(data: Mapping[str, Any], source: str = "<sweep>",
                    base: str | os.PathLike | None = None) -> Sweep:
    """Build and check a sweep from parsed TOML (see the module documentation).

    Every grid point is checked as a scenario here, so that a bad value fails before any run.

    Parameters
    ----------
    data : mapping
        The parsed sweep file.
    source : str
        The file name for the messages.
    base : path, optional
        The folder relative paths are relative to [default: the folder of ``source``].

    Returns
    -------
    Sweep

    Raises
    ------
    ConfigError
        Unknown key (with the closest known key), a missing or unreadable bundle, scenario or
        plant, an empty grid, a grid key that is not a scenario key, a grid value that makes an
        invalid scenario, a negative uncertainty; one line naming the file and the key.
    """
    from rptcal.runtime.scenario import scenario_from_dict

    w = source
    base = Path(base) if base is not None else Path(source).resolve().parent
    _unknown(w, "", data.keys(), SWEEP_KEYS)
    for key in ("bundle", "scenario"):
        if key not in data:
            raise ConfigError(f"{w}: missing key '{key}'")
    bundle = _path(w, "bundle", data["bundle"], base, "bundle")
    raw_sc = data["scenario"]
    if isinstance(raw_sc, list):
        if not raw_sc:
            raise ConfigError(f"{w}: 'scenario' is an empty list")
        scenarios = tuple(_path(w, f"scenario[{i}]", s, base, "scenario file")
                          for i, s in enumerate(raw_sc, start=1))
        if len(set(scenarios)) != len(scenarios):
            raise ConfigError(f"{w}: 'scenario' lists a file twice")
    else:
        scenarios = (_path(w, "scenario", raw_sc, base, "scenario file"),)
    plant = None
    if data.get("plant") is not None:
        plant = _path(w, "plant", data["plant"], base, "plant file")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{w}: 'description' must be a string")
    sc_data = {}
    for s in scenarios:
        d = _read_toml(s, "a scenario file")
        scenario_from_dict(d, source=s)            # the scenario itself must be valid
        sc_data[s] = d
    grid = _grid(w, data["grid"], sc_data) if "grid" in data else {}

    mc_n, mc_seed, mc_std, dtc_residual = 0, 0, {}, 0.0
    if "monte_carlo" in data:
        mc = data["monte_carlo"]
        if not isinstance(mc, Mapping):
            raise ConfigError(f"{w}: 'monte_carlo' must be a table [monte_carlo]")
        _unknown(w, "monte_carlo", mc.keys(), MC_KEYS)
        if "n" not in mc:
            raise ConfigError(f"{w}: missing key 'monte_carlo.n' (the number of draws)")
        mc_n = _whole(w, "monte_carlo.n", mc["n"], 1, MAX_RUNS)
        mc_seed = _whole(w, "monte_carlo.seed", mc.get("seed", 0), 0, 2**63 - 1)
        std = mc.get("std", {})
        if not isinstance(std, Mapping):
            raise ConfigError(f"{w}: 'monte_carlo.std' must be a table [monte_carlo.std]")
        _unknown(w, "monte_carlo.std", std.keys(), tuple(MC_PARAMETERS))
        mc_std = {k: _std_pair(w, f"monte_carlo.std.{k}", v, MC_PARAMETERS[k][3])
                  for k, v in std.items()}
        r = mc.get("dtc_residual", 0.0)
        if isinstance(r, bool) or not isinstance(r, numbers.Real) or not math.isfinite(r):
            raise ConfigError(f"{w}: 'monte_carlo.dtc_residual' must be a number, got {r!r}")
        if r < 0:
            raise ConfigError(f"{w}: 'monte_carlo.dtc_residual' = {r!r} is a negative "
                              "uncertainty (a scale of calibrated_rmse, ≥ 0)")
        dtc_residual = float(r)
    if not grid and not mc_n and len(scenarios) == 1:
        raise ConfigError(f"{w}: nothing to sweep: give a [grid], a [monte_carlo] table or a "
                          "list of scenarios")
    sweep = Sweep(source=w, bundle=bundle, scenarios=scenarios, plant=plant, grid=grid,
                  mc_n=mc_n, mc_seed=mc_seed, mc_std=mc_std, dtc_residual=dtc_residual,
                  description=description, scenario_data=sc_data)
    if sweep.n_runs > MAX_RUNS:
        raise ConfigError(f"{w}: {sweep.n_runs} runs, more than {MAX_RUNS}")
    for s in scenarios:
        for point in _points(grid):
            _point_scenario(sweep, s, point)
    return sweep


def _points(grid: Mapping[str, Sequence[Any]]):
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def _point_scenario(sweep: Sweep, scenario: str, point: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario TOML of one grid point, checked (ConfigError naming the grid key)."""
    from rptcal.runtime.scenario import scenario_from_dict

    data = copy.deepcopy(sweep.scenario_data[scenario])
    for k, v in point.items():
        _set_key(data, k, v)
    try:
        scenario_from_dict(data, source=scenario)
    except ConfigError as exc:
        msg = str(exc)
        named = [k for k in point if f"'{k}'" in msg]
        what = (f"[grid] '{named[0]}' = {point[named[0]]!r}" if named else
                "[grid] point " + ", ".join(f"{k} = {v!r}" for k, v in point.items()))
        raise ConfigError(f"{sweep.source}: {what} gives an invalid scenario ({msg})") from None
    return data


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file (TOML, see the module documentation).

    Parameters
    ----------
    path : path
        The sweep file.

    Returns
    -------
    Sweep

    Raises
    ------
    ConfigError
        See :func:`sweep_from_dict`; also a missing file or a TOML syntax error.
    """
    name = os.fspath(path)
    data = _read_toml(name, "a sweep file")
    return sweep_from_dict(data, source=name, base=Path(name).resolve().parent)


# --- Monte-Carlo draws ----------------------------------------------------------------------------

def _nominal(sweep: Sweep, bundle) -> tuple[dict[str, tuple[float, float]],
                                            dict[str, tuple[float, float]], tuple[float, float]]:
    """The bundle's values and uncertainties of the drawn parameters, and the DTC residual std.

    Returns
    -------
    (values, stds, dtc_std)
        ``{parameter: (runner1, runner2)}`` twice, and the DTC bias std per drive [N·m].
    """
    from rptcal.console import warn

    values, stds = {}, {}
    for name, (group, attr, std_attr, _unit) in MC_PARAMETERS.items():
        v, s = [], []
        for i in (1, 2):
            g = group.format(i=i)
            if not bundle.has(g) or attr not in bundle.group(g).attrs:
                raise ConfigError(f"{sweep.source}: [monte_carlo]: the bundle {sweep.bundle} has no "
                                  f"{g} attribute '{attr}'")
            attrs = bundle.group(g).attrs
            v.append(float(attrs[attr]))
            if name in sweep.mc_std:
                s.append(sweep.mc_std[name][i - 1])
                continue
            sd = attrs.get(std_attr)
            try:
                sd = float(sd)
            except (TypeError, ValueError):
                sd = math.nan
            if math.isnan(sd):
                warn(f"{sweep.source}: [monte_carlo]: {g} has no finite '{std_attr}'; {name} of "
                     f"runner{i} is held at its value (give monte_carlo.std.{name})")
                sd = 0.0
            if sd < 0 or not math.isfinite(sd):
                raise ConfigError(f"{sweep.source}: [monte_carlo]: {g} '{std_attr}' = {sd!r} is a "
                                  f"negative uncertainty (give monte_carlo.std.{name} ≥ 0)")
            s.append(sd)
        values[name], stds[name] = (v[0], v[1]), (s[0], s[1])
    dtc = [0.0, 0.0]
    if sweep.dtc_residual > 0:
        for i in (1, 2):
            g = f"/dtc/runner{i}"
            if not bundle.has(g):
                raise ConfigError(f"{sweep.source}: 'monte_carlo.dtc_residual': the bundle has no "
                                  f"{g} (no DTC calibration to perturb)")
            rmse = bundle.group(g).attrs.get("calibrated_rmse")
            try:
                rmse = float(rmse)
            except (TypeError, ValueError):
                rmse = math.nan
            if not (math.isfinite(rmse) and rmse >= 0):
                raise ConfigError(f"{sweep.source}: 'monte_carlo.dtc_residual': {g} has no finite "
                                  "'calibrated_rmse' ≥ 0 to scale")
            dtc[i - 1] = sweep.dtc_residual * rmse
    return values, stds, (dtc[0], dtc[1])


def _draws(sweep: Sweep, bundle) -> list[dict[str, float]]:
    """The Monte-Carlo draws, each ``{"runnerN.J_a": …, "runnerN.dtc_offset": …}``.

    Normal draws around the bundle's values, redrawn where a value would be unphysical (J ≤ 0,
    α or β < 0). Drawn in the parent from one generator, so that every scheduler gets the same.
    """
    values, stds, dtc = _nominal(sweep, bundle)
    rng = np.random.default_rng(sweep.mc_seed)
    out = []
    for _ in range(sweep.mc_n):
        d: dict[str, float] = {}
        for name in MC_PARAMETERS:
            for i in (0, 1):
                mu, sd = values[name][i], stds[name][i]
                x = mu
                for _try in range(1000):
                    x = float(mu + sd * rng.standard_normal()) if sd > 0 else mu
                    if (x > 0.0) if name.startswith("J") else (x >= 0.0):
                        break
                else:
                    raise ConfigError(f"{sweep.source}: [monte_carlo]: {name} of runner{i + 1} = "
                                      f"{mu:g} ± {sd:g} gives no physical draw (a value ≤ 0)")
                d[f"runner{i + 1}.{name}"] = x
        for i in (0, 1):
            d[f"runner{i + 1}.dtc_offset"] = float(dtc[i] * rng.standard_normal()) \
                if dtc[i] > 0 else 0.0
        out.append(d)
    return out


# --- one run (runs in a worker: plain arguments only) ---------------------------------------------

_CACHE: dict[tuple, Any] = {}


def _cached(kind: str, path: str, make: Callable[[], Any], *extra) -> Any:
    """Per-process cache of a loaded file, keyed by its path, size and modification time."""
    st = os.stat(path)
    key = (kind, path, st.st_size, st.st_mtime_ns, *extra)
    if key not in _CACHE:
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = make()
    return _CACHE[key]


def _apply_draw(params, draw: Mapping[str, float]):
    """The emulator's parameters with a Monte-Carlo draw (``dataclasses.replace``)."""
    from rptcal.dtc import DTCCalibration
    from rptcal.friction import LinearFriction

    dtc = []
    for i, cal in enumerate(params.dtc, start=1):
        off = draw.get(f"runner{i}.dtc_offset", 0.0)
        if cal is not None and off != 0.0:
            cal = DTCCalibration(cal.omega, cal.tau_target, np.asarray(cal.tau_setpoint) + off)
        dtc.append(cal)
    return dataclasses.replace(
        params,
        J_a=(draw["runner1.J_a"], draw["runner2.J_a"]),
        J_b=(draw["runner1.J_b"], draw["runner2.J_b"]),
        friction_a=(LinearFriction(draw["runner1.alpha"], draw["runner1.beta"]),
                    LinearFriction(draw["runner2.alpha"], draw["runner2.beta"])),
        dtc=tuple(dtc))


def flatten_summary(obj: Any, prefix: str = "") -> dict[str, Any]:
    """The numeric leaves of a summary, keyed by dotted paths (lists: ``name[1]``, 1-based).

    Parameters
    ----------
    obj : dict, list or scalar
        The ``emulate --json`` summary (or a part of it).
    prefix : str
        Key of ``obj`` itself.

    Returns
    -------
    dict
        ``{path: float, int or bool}``; strings and None are left out.
    """
    out: dict[str, Any] = {}
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            out.update(flatten_summary(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, (list, tuple, np.ndarray)):
        for i, v in enumerate(list(obj), start=1):
            out.update(flatten_summary(v, f"{prefix}[{i}]"))
    elif isinstance(obj, (bool, np.bool_)):
        out[prefix] = bool(obj)
    elif isinstance(obj, numbers.Integral):
        out[prefix] = int(obj)
    elif isinstance(obj, numbers.Real):
        out[prefix] = float(obj)
    return out


def run_one(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run one emulation of a sweep and return its row (never raises for a failed run).

    Parameters
    ----------
    spec : mapping
        Plain values only (it crosses process and machine boundaries): ``index`` (int),
        ``inputs`` (the row's input columns), ``bundle``, ``scenario`` (paths), ``scenario_data``
        (the grid point's parsed scenario TOML), ``plant`` (path or None), ``draw`` (the
        Monte-Carlo values or None).

    Returns
    -------
    dict
        ``run``, the inputs, ``status`` (``"ok"``/``"failed"``), ``error`` and the flattened
        measures of :meth:`rptcal.runtime.run.Run.summary` plus ``fault.t`` [s] and
        ``fault.code``.
    """
    row: dict[str, Any] = {"run": int(spec["index"])}
    row.update(spec["inputs"])
    try:
        measures = _emulate(spec)
    except Exception as exc:  # a failed run is a row, the sweep goes on
        msg = str(exc).replace("\n", " ").strip()
        if not isinstance(exc, RptcalError):
            msg = f"{type(exc).__name__}: {msg}"
        row.update(status="failed", error=msg)
        return row
    row.update(status="ok", error="")
    row.update(measures)
    return row


def _emulate(spec: Mapping[str, Any]) -> dict[str, Any]:
    from rptcal.bundle import load
    from rptcal.runtime.emulator import EmulatorParams
    from rptcal.runtime.plant import EmulatorRig, HydraulicSetup
    from rptcal.runtime.scenario import scenario_from_dict
    from rptcal.runtime.simulate import simulate

    bundle_path = spec["bundle"]
    sc = scenario_from_dict(spec["scenario_data"], source=spec["scenario"])
    bundle = _cached("bundle", bundle_path, lambda: load(bundle_path))
    params = _cached("params", bundle_path,
                     lambda: EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead),
                     sc.mode, sc.fallhead)
    if spec.get("plant"):
        from rptcal.runtime.plant_file import load_plant

        plant = _cached("plant", spec["plant"], lambda: load_plant(spec["plant"]))
    else:
        plant = _cached("rig", bundle_path,
                        lambda: EmulatorRig.from_bundle(bundle, drive_lag=sc.plant.drive_lag),
                        sc.plant.drive_lag)
    draw = spec.get("draw")
    if draw:
        if plant.hydraulic is None:          # the hydraulic setup stays the bundle's nominal one
            plant = dataclasses.replace(plant, hydraulic=HydraulicSetup(params.J_a,
                                                                        params.friction_a))
        params = _apply_draw(params, draw)
    run = simulate(sc, params, plant, progress=False)
    out = flatten_summary(run.summary())
    fault = run.first_fault()
    out["fault.t"] = fault[0] if fault is not None else math.nan
    out["fault.code"] = fault[1] if fault is not None else 0
    return out


# --- the whole sweep -------------------------------------------------------------------------------

def check_bundle(sweep: Sweep):
    """Load the sweep's bundle and check that it gives the emulator of each scenario.

    Parameters
    ----------
    sweep : Sweep
        The checked sweep.

    Returns
    -------
    rptcal.bundle.Bundle

    Raises
    ------
    ConfigError
        The bundle cannot be loaded or lacks what the emulator needs (naming the sweep file
        and the key ``bundle``).
    """
    from rptcal.bundle import load
    from rptcal.runtime.emulator import EmulatorParams
    from rptcal.runtime.scenario import scenario_from_dict

    try:
        bundle = load(sweep.bundle)
        for s in sweep.scenarios:
            sc = scenario_from_dict(sweep.scenario_data[s], source=s)
            EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead)
    except RptcalError as exc:
        raise ConfigError(f"{sweep.source}: 'bundle': {exc}".replace("\n", " ")) from None
    return bundle


def run_specs(sweep: Sweep) -> list[dict[str, Any]]:
    """The runs of a sweep as plain dictionaries for :func:`run_one`, in run order.

    Parameters
    ----------
    sweep : Sweep
        The checked sweep.

    Returns
    -------
    list of dict
    """
    draws: list[dict[str, float] | None] = [None]
    if sweep.mc_n:
        draws = _draws(sweep, check_bundle(sweep))
    specs = []
    many = len(sweep.scenarios) > 1
    for s in sweep.scenarios:
        for point in _points(sweep.grid):
            data = _point_scenario(sweep, s, point)
            for k, draw in enumerate(draws):
                inputs: dict[str, Any] = {}
                if many:
                    inputs["scenario"] = s
                inputs.update(point)
                if draw is not None:
                    inputs[f"{INPUT_PREFIX}draw"] = k
                    inputs.update({INPUT_PREFIX + n: v for n, v in draw.items()})
                specs.append({"index": len(specs), "inputs": inputs, "bundle": sweep.bundle,
                              "scenario": s, "scenario_data": data, "plant": sweep.plant,
                              "draw": draw})
    return specs


def _pool_context():
    import multiprocessing as mp

    if sys.platform.startswith("linux"):
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["rptcal.sweep", "rptcal.runtime.simulate"])
        return ctx
    return mp.get_context("spawn")


def _run_pool(specs, jobs: int, advance: Callable[[int], None]) -> list[dict[str, Any]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    results: list[dict[str, Any] | None] = [None] * len(specs)
    ex = ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=_pool_context())
    try:
        futures = {ex.submit(run_one, s): s["index"] for s in specs}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            advance(1)
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    return results  # type: ignore[return-value]


_SCHEDULER = re.compile(r"^(tcp|tls|ucx|ws|wss)://[^\s/:]+(:\d+)?/?$")


def _run_dask(specs, address: str, advance: Callable[[int], None]) -> list[dict[str, Any]]:
    if not _SCHEDULER.match(address):
        raise InputError(f"--scheduler {address!r}: expected a Dask scheduler address "
                         "tcp://HOST:PORT")
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'rptcal[sweep]' (dask[distributed])"
                         ) from None
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect to the Dask scheduler "
                         f"({type(exc).__name__}: {exc})".replace("\n", " ")) from None
    try:
        futures = client.map(run_one, specs, key=[f"rptcal-sweep-{os.getpid()}-{time.time_ns()}-"
                                                  f"{s['index']}" for s in specs])
        rows = []
        for spec, fut in zip(specs, futures, strict=True):   # in run order
            try:
                rows.append(fut.result())
            except Exception as exc:   # run_one never raises: a worker died or was lost
                raise RptcalError(f"--scheduler {address}: run {spec['index']} was lost on the "
                                  f"cluster ({type(exc).__name__}: {exc})".replace("\n", " ")
                                  ) from None
            advance(1)
        return rows
    finally:
        client.close()


def run_sweep(sweep: Sweep, *, jobs: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> list[dict[str, Any]]:
    """Run every emulation of a sweep and return the rows in run order.

    Parameters
    ----------
    sweep : Sweep
        The checked sweep (:func:`load_sweep`).
    jobs : int, optional
        Worker processes of the local pool [default: :func:`rptcal.cores.usable_cores`]; 1 runs
        in this process.
    scheduler : str, optional
        A Dask distributed scheduler ``tcp://HOST:PORT``: the runs go to its workers instead
        (the bundle, scenario and plant paths must be readable there).
    progress : bool
        Show progress on stderr.

    Returns
    -------
    list of dict
        One row per run (:func:`run_one`), ordered by ``run``.

    Raises
    ------
    ConfigError, InputError
        A bad bundle or Monte-Carlo setting; a bad or unreachable scheduler; Dask missing.
    """
    from rptcal.console import Progress
    from rptcal.cores import usable_cores

    jobs = usable_cores() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"--jobs {jobs}: must be ≥ 1")
    specs = run_specs(sweep)
    bar = Progress("sweep", len(specs)) if progress else None
    advance = bar.advance if bar is not None else (lambda n: None)
    try:
        if scheduler:
            rows = _run_dask(specs, scheduler, advance)
        elif jobs == 1 or len(specs) == 1:
            rows = []
            for s in specs:
                rows.append(run_one(s))
                advance(1)
        else:
            rows = _run_pool(specs, jobs, advance)
    finally:
        if bar is not None:
            bar.close()
    rows = sorted(rows, key=lambda r: r["run"])
    if [r["run"] for r in rows] != list(range(len(specs))):
        raise RptcalError(f"{sweep.source}: the scheduler returned {len(rows)} rows for "
                          f"{len(specs)} runs")
    return rows


def rows_frame(rows: Sequence[Mapping[str, Any]]):
    """The sweep table: one row per run, the input columns first, then ``status``, ``error``
    and the measures in order of first appearance (a measure a run lacks is NaN).

    Parameters
    ----------
    rows : sequence of dict
        The rows of :func:`run_sweep`.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    columns: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k in ("status", "error"):
                continue
            columns.setdefault(k, None)
    first = list(rows[0]) if rows else []
    inputs = first[:first.index("status")] if "status" in first else first
    rest = [c for c in columns if c not in inputs]
    frame = pd.DataFrame.from_records(list(rows), columns=inputs + ["status", "error"] + rest)
    for c in rest:
        if frame[c].dtype == object:       # bools with gaps (failed rows): keep them numeric
            frame[c] = pd.to_numeric(frame[c].map(lambda v: math.nan if v is None else v),
                                     errors="coerce")
    return frame
