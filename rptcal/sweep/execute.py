"""Running a sweep (SPEC §7.3): one emulation per run, on a local process pool or on Dask.

:func:`run_one` runs in a worker and takes plain values only (they cross process and machine
boundaries); a failed run is a row with ``status = "failed"``, never an exception. The bundle,
its emulator parameters, the plant and the rig are loaded once per worker process
(:func:`_cached`). :func:`run_sweep` hands the runs to a :class:`concurrent.futures.
ProcessPoolExecutor` or to a Dask distributed cluster and returns the rows in run order; the
rows are the same either way (only the ``timing.*`` wall times differ).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rptcal.errors import InputError, RptcalError
from rptcal.options.commands import scheduler_error
from rptcal.sweep.file import Sweep
from rptcal.sweep.specs import run_specs
from rptcal.sweep.table import flatten_summary

__all__ = ["run_one", "run_sweep"]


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


def _run_dask(specs, address: str, advance: Callable[[int], None]) -> list[dict[str, Any]]:
    if (msg := scheduler_error(address)) is not None:
        raise InputError(msg)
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

