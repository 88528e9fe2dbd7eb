"""The sweep file (SPEC §7.3): read and check it, and the scenario of each grid point.

The format is described in :mod:`rptcal.sweep`. :func:`load_sweep` checks everything a run
needs before any run: the bundle, scenario and plant paths, every scenario, the grid keys (the
scenario keys of :func:`scenario_keys`) and the scenario of every grid point, and the Monte-Carlo
settings. Keys, types and the one-line messages are those of :mod:`rptcal.io.config`.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import numbers
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from rptcal.bundle.layout import friction_group, inertia_group
from rptcal.errors import ConfigError
from rptcal.io.config import (
    did_you_mean,
    read_toml,
    reject_unknown,
    require,
    string,
    table,
    whole,
)

__all__ = ["SWEEP_KEYS", "MC_KEYS", "MC_PARAMETERS", "INPUT_PREFIX", "MAX_RUNS", "Sweep",
           "scenario_keys", "sweep_from_dict", "load_sweep", "grid_points", "point_scenario"]

#: Keys of a sweep file.
SWEEP_KEYS = ("bundle", "scenario", "plant", "description", "grid", "monte_carlo")
#: Keys of its ``[monte_carlo]`` table.
MC_KEYS = ("n", "seed", "std", "dtc_residual")
#: The drawn parameters (keys of ``[monte_carlo.std]``) and their bundle attributes: the group
#: (runner number → path, from :mod:`rptcal.bundle.layout`), value, std, unit.
MC_PARAMETERS = {"J_a": (partial(inertia_group, "hydraulic"), "J", "J_std", "kg·m²"),
                 "J_b": (partial(inertia_group, "emulator"), "J", "J_std", "kg·m²"),
                 "alpha": (partial(friction_group, "hydraulic"), "alpha", "alpha_std", "N·m·s"),
                 "beta": (partial(friction_group, "hydraulic"), "beta", "beta_std", "N·m")}
#: Prefix of the Monte-Carlo input columns.
INPUT_PREFIX = "mc."
#: Largest number of runs of one sweep.
MAX_RUNS = 1_000_000
_PROFILE_KEY = re.compile(r"^profile\[(\d+)\]\.(\w+)$")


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
    from rptcal.runtime.plant_params import SpeedController
    from rptcal.runtime.scenario import EmulatorSettings, Excitation, PlantOptions

    keys = ["mode", "fallhead", "duration", "dt", "release_at", "interp"]
    for section, cls in (("pmsm1", SpeedController), ("pmsm2", SpeedController),
                         ("plant", PlantOptions), ("emulator", EmulatorSettings),
                         ("excitation", Excitation)):
        keys += [f"{section}.{f.name}" for f in dataclasses.fields(cls)]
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


def _uncertainty(where: str, key: str, value: Any, unit: str, why: str) -> float:
    """A finite number ≥ 0 (a standard deviation or a scale of one) [``unit``]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        unit_text = f" [{unit}]" if unit else ""
        raise ConfigError(f"{where}: '{key}' must be a number{unit_text}, got {value!r}")
    if value < 0:
        raise ConfigError(f"{where}: '{key}' = {value!r} is a negative uncertainty ({why})")
    return float(value)


def _std_pair(where: str, key: str, value: Any, unit: str) -> tuple[float, float]:
    vals = value if isinstance(value, list) else [value, value]
    if len(vals) != 2:
        raise ConfigError(f"{where}: '{key}' must be one number or [runner1, runner2], got "
                          f"{value!r}")
    why = f"a standard deviation must be ≥ 0 {unit}"
    return (_uncertainty(where, key, vals[0], unit, why),
            _uncertainty(where, key, vals[1], unit, why))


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
    raw = table(where, "grid", raw)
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
                raise ConfigError(f"{where}: [grid] '{k}' is not a scenario key"
                                  f"{did_you_mean(k, known)}")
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
    reject_unknown(w, "", data.keys(), SWEEP_KEYS)
    bundle, raw_sc = (require(w, data, key) for key in ("bundle", "scenario"))
    bundle = _path(w, "bundle", bundle, base, "bundle")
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
    description = string(w, "description", data.get("description", ""))
    sc_data = {}
    for s in scenarios:
        d = read_toml(s, "a scenario file")[1]
        scenario_from_dict(d, source=s)            # the scenario itself must be valid
        sc_data[s] = d
    grid = _grid(w, data["grid"], sc_data) if "grid" in data else {}

    mc_n, mc_seed, mc_std, dtc_residual = 0, 0, {}, 0.0
    if "monte_carlo" in data:
        mc = table(w, "monte_carlo", data["monte_carlo"])
        reject_unknown(w, "monte_carlo", mc.keys(), MC_KEYS)
        mc_n = whole(w, "monte_carlo.n", require(w, mc, "n", "monte_carlo",
                                                 why="the number of draws"), 1, MAX_RUNS)
        mc_seed = whole(w, "monte_carlo.seed", mc.get("seed", 0), 0, 2**63 - 1)
        std = table(w, "monte_carlo.std", mc.get("std", {}))
        reject_unknown(w, "monte_carlo.std", std.keys(), tuple(MC_PARAMETERS))
        mc_std = {k: _std_pair(w, f"monte_carlo.std.{k}", v, MC_PARAMETERS[k][3])
                  for k, v in std.items()}
        dtc_residual = _uncertainty(w, "monte_carlo.dtc_residual", mc.get("dtc_residual", 0.0),
                                    "", "a scale of calibrated_rmse, ≥ 0")
    if not grid and not mc_n and len(scenarios) == 1:
        raise ConfigError(f"{w}: nothing to sweep: give a [grid], a [monte_carlo] table or a "
                          "list of scenarios")
    sweep = Sweep(source=w, bundle=bundle, scenarios=scenarios, plant=plant, grid=grid,
                  mc_n=mc_n, mc_seed=mc_seed, mc_std=mc_std, dtc_residual=dtc_residual,
                  description=description, scenario_data=sc_data)
    if sweep.n_runs > MAX_RUNS:
        raise ConfigError(f"{w}: {sweep.n_runs} runs, more than {MAX_RUNS}")
    for s in scenarios:
        for point in grid_points(grid):
            point_scenario(sweep, s, point)
    return sweep


def grid_points(grid: Mapping[str, Sequence[Any]]):
    """The grid points ``{key: value}`` in run order (the last key fastest)."""
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def point_scenario(sweep: Sweep, scenario: str, point: Mapping[str, Any]) -> dict[str, Any]:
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
    name, data = read_toml(path, "a sweep file")
    return sweep_from_dict(data, source=name, base=Path(name).resolve().parent)
