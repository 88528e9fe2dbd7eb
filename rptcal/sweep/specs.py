"""The runs of a sweep (SPEC §7.3): one plain dictionary per run, and the Monte-Carlo draws.

Runs are the cartesian product scenario × grid point × draw, the draw innermost. The draws are
made here, in the parent, from one generator: normal draws of the emulator's parameters around
the bundle's values with the bundle's uncertainties (or ``[monte_carlo.std]``), and a bias of
each DTC table scaled by its ``calibrated_rmse``. Every scheduler gets the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rptcal.bundle.layout import dtc_group
from rptcal.errors import ConfigError, RptcalError
from rptcal.sweep.file import INPUT_PREFIX, MC_PARAMETERS, Sweep, grid_points, point_scenario

__all__ = ["check_bundle", "run_specs"]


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
            g = group(i)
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
            g = dtc_group(i)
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


# --- the runs --------------------------------------------------------------------------------------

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
        for point in grid_points(sweep.grid):
            data = point_scenario(sweep, s, point)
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

