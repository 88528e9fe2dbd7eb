"""Running a sweep (SPEC §7.3): the emulations of its runs, on a local process pool or on Dask.

The runs go to the workers in *chunks* (:func:`chunks`: about four per worker, balanced, at
most :data:`MAX_CHUNK` runs each), so that the cost of a task (sending it, its result, the
scheduler's bookkeeping) is paid per chunk, not per run. :func:`run_chunk` runs in a worker and
takes plain values only (they cross process and machine boundaries): it prepares each run,
advances the runs that share a time base together (:func:`rptcal.runtime.batch.run_loops`, at
most :data:`BATCH_RUNS` at a time) and returns one row per run; a failed run is a row with
``status = "failed"``, never an exception. :func:`run_one` is the same for one run. The bundle,
its emulator parameters, the plant and the rig are loaded once per worker process
(:func:`_cached`), and the packed parameter buffers are reused between runs that differ only
where packing does not look (e.g. PI gains: :func:`rptcal.runtime.simulate.prepare_loop`).
:func:`run_sweep` hands the chunks to a :class:`concurrent.futures.ProcessPoolExecutor` or to a
Dask distributed cluster and returns the rows in run order; the rows are the same either way,
and the same as one run at a time (only the ``timing.*`` wall times differ).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from rptcal.errors import InputError, RptcalError
from rptcal.options.commands import scheduler_error
from rptcal.sweep.file import Sweep
from rptcal.sweep.specs import run_specs
from rptcal.sweep.table import flatten_summary

__all__ = ["run_one", "run_chunk", "run_sweep", "chunks", "MAX_CHUNK", "BATCH_RUNS"]

#: Chunks per worker (:func:`chunks`): a few, so that a slow worker does not hold up the end.
CHUNKS_PER_WORKER = 4
#: Most runs in one chunk: the end of a sweep waits for at most one chunk of one worker.
MAX_CHUNK = 25
#: Most runs advanced together in one batch (each holds its output, ~6 MB for 20 s at 1 kHz).
BATCH_RUNS = 8


# --- one run (runs in a worker: plain arguments only) ---------------------------------------------

_CACHE: dict[tuple, Any] = {}
#: Packed closed-loop buffers of this worker (:func:`rptcal.runtime.simulate.prepare_loop`).
_PACK_CACHE: dict[tuple, Any] = {}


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


def _failed_row(spec: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    row: dict[str, Any] = {"run": int(spec["index"])}
    row.update(spec["inputs"])
    msg = str(exc).replace("\n", " ").strip()
    if not isinstance(exc, RptcalError):
        msg = f"{type(exc).__name__}: {msg}"
    row.update(status="failed", error=msg)
    return row


def _ok_row(spec: Mapping[str, Any], measures: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"run": int(spec["index"])}
    row.update(spec["inputs"])
    row.update(status="ok", error="")
    row.update(measures)
    return row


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
    try:
        measures = _emulate(spec)
    except Exception as exc:  # a failed run is a row, the sweep goes on
        return _failed_row(spec, exc)
    return _ok_row(spec, measures)


def run_chunk(specs: Sequence[Mapping[str, Any]], batch_runs: int | None = None
              ) -> list[dict[str, Any]]:
    """Run several emulations of a sweep (one task) and return their rows, in the given order.

    The runs are prepared one after the other; consecutive runs on one time base (duration and
    sample time) advance together, at most :data:`BATCH_RUNS` at a time
    (:func:`rptcal.runtime.batch.run_loops`: the same numbers as one at a time). Each run's
    ``timing.*`` is its share of its batch's wall time.

    Parameters
    ----------
    specs : sequence of mapping
        As for :func:`run_one`.
    batch_runs : int, optional
        Most runs advanced together [default: :data:`BATCH_RUNS`] (the parent passes its value,
        so that a worker batches as the parent says).

    Returns
    -------
    list of dict
        The rows of :func:`run_one`, one per spec (a failed run is a failed row).
    """
    from rptcal.runtime.simulate import prepare_loop

    most = max(1, int(BATCH_RUNS if batch_runs is None else batch_runs))
    rows: list[dict[str, Any] | None] = [None] * len(specs)
    pending: list[tuple[int, Any]] = []
    for i, spec in enumerate(specs):
        try:
            sc, params, plant = _inputs(spec)
            setup = prepare_loop(sc, params, plant, pack_cache=_PACK_CACHE)
        except Exception as exc:  # a failed run is a row, the sweep goes on
            rows[i] = _failed_row(spec, exc)
            continue
        if pending and ((setup.n, setup.dt) != (pending[0][1].n, pending[0][1].dt)
                        or len(pending) >= most):
            _run_batch(specs, pending, rows)
            pending = []
        pending.append((i, setup))
    if pending:
        _run_batch(specs, pending, rows)
    return rows  # type: ignore[return-value]


def _run_batch(specs, pending: list[tuple[int, Any]], rows: list) -> None:
    """Advance prepared runs together and put their rows into ``rows``."""
    from rptcal.runtime.batch import run_loops
    from rptcal.runtime.simulate import finish_loop

    try:
        wall = run_loops([s for _, s in pending])
    except Exception:  # pragma: no cover - the kernels do not raise; one at a time then
        for i, _s in pending:
            rows[i] = run_one(specs[i])
        return
    for i, setup in pending:
        try:
            rows[i] = _ok_row(specs[i], _measures(finish_loop(setup, wall / len(pending))))
        except Exception as exc:  # a failed run is a row, the sweep goes on
            rows[i] = _failed_row(specs[i], exc)


def _inputs(spec: Mapping[str, Any]):
    """The scenario, the emulator's parameters and the plant of a run (cached per worker)."""
    from rptcal.bundle import load
    from rptcal.runtime.emulator import EmulatorParams
    from rptcal.runtime.plant_params import EmulatorRig, HydraulicSetup
    from rptcal.runtime.scenario import scenario_from_dict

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
    return sc, params, plant


def _measures(run) -> dict[str, Any]:
    """A run's measures: the flattened summary, ``fault.t`` [s] and ``fault.code``."""
    out = flatten_summary(run.summary())
    fault = run.first_fault()
    out["fault.t"] = fault[0] if fault is not None else math.nan
    out["fault.code"] = fault[1] if fault is not None else 0
    return out


def _emulate(spec: Mapping[str, Any]) -> dict[str, Any]:
    from rptcal.runtime.simulate import simulate

    sc, params, plant = _inputs(spec)
    return _measures(simulate(sc, params, plant, progress=False, pack_cache=_PACK_CACHE))


# --- the whole sweep -------------------------------------------------------------------------------

def _pool_context():
    import multiprocessing as mp

    if sys.platform.startswith("linux"):
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["rptcal.sweep", "rptcal.runtime.simulate",
                                   "rptcal.runtime.batch"])
        return ctx
    return mp.get_context("spawn")


def chunks(specs: Sequence[Any], workers: int) -> list[list[Any]]:
    """Split the runs into consecutive chunks of balanced sizes for ``workers`` workers.

    About :data:`CHUNKS_PER_WORKER` chunks per worker, more where a chunk would exceed
    :data:`MAX_CHUNK` runs; sizes differ by at most one.

    Parameters
    ----------
    specs : sequence
        The runs, in run order.
    workers : int
        Workers (processes, or Dask worker threads) that take chunks.

    Returns
    -------
    list of list
        The chunks, in run order (their concatenation is ``specs``).
    """
    n = len(specs)
    if n == 0:
        return []
    count = max(CHUNKS_PER_WORKER * max(1, int(workers)), -(-n // MAX_CHUNK))
    count = min(n, count)
    size, extra = divmod(n, count)
    out, start = [], 0
    for c in range(count):
        stop = start + size + (1 if c < extra else 0)
        out.append(list(specs[start:stop]))
        start = stop
    return out


def _run_pool(specs, jobs: int, advance: Callable[[int], None]) -> list[dict[str, Any]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    workers = min(jobs, len(specs))
    parts = chunks(specs, workers)
    results: list[list[dict[str, Any]] | None] = [None] * len(parts)
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context())
    try:
        futures = {ex.submit(run_chunk, part, BATCH_RUNS): c for c, part in enumerate(parts)}
        for fut in as_completed(futures):
            c = futures[fut]
            results[c] = fut.result()
            advance(len(parts[c]))
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    return [row for part in results for row in part]  # type: ignore[union-attr]


def _dask_workers(client) -> int:
    """Worker threads of the cluster now (at least 1)."""
    try:
        info = client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))
    except Exception:  # pragma: no cover - an old or odd scheduler: chunk for one worker
        return 1


def _run_dask(specs, address: str, advance: Callable[[int], None]) -> list[dict[str, Any]]:
    if (msg := scheduler_error(address)) is not None:
        raise InputError(msg)
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'rptcal[sweep]' (dask[distributed])"
                         ) from None
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect to the Dask scheduler "
                         f"({type(exc).__name__}: {exc})".replace("\n", " ")) from None
    try:
        parts = chunks(specs, _dask_workers(client))
        tag = f"rptcal-sweep-{os.getpid()}-{time.time_ns()}"
        futures = client.map(run_chunk, parts, batch_runs=BATCH_RUNS,
                             key=[f"{tag}-{p[0]['index']}" for p in parts])
        where = {fut.key: c for c, fut in enumerate(futures)}
        results: list[list[dict[str, Any]] | None] = [None] * len(parts)
        for fut in as_completed(futures, loop=client.loop):
            c = where[fut.key]
            try:
                results[c] = fut.result()
            except Exception as exc:   # run_chunk never raises: a worker died or was lost
                first, last = parts[c][0]["index"], parts[c][-1]["index"]
                what = f"run {first} was" if first == last else f"runs {first}–{last} were"
                raise RptcalError(f"--scheduler {address}: {what} lost on the cluster "
                                  f"({type(exc).__name__}: {exc})".replace("\n", " ")) from None
            advance(len(parts[c]))
        return [row for part in results for row in part]  # type: ignore[union-attr]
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
        One row per run (:func:`run_one`), ordered by ``run``; the same rows whichever the
        scheduler, and as one run at a time (the ``timing.*`` wall times aside).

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
            for part in chunks(specs, 1):
                rows.extend(run_chunk(part, BATCH_RUNS))
                advance(len(part))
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

