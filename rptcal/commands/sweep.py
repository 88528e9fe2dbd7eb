"""``rptcal sweep``: a grid or a Monte-Carlo set of closed-loop emulations (SPEC §7.3).

Reads and checks the sweep file (:mod:`rptcal.sweep`: the bundle, the scenarios, every grid
point, the Monte-Carlo settings) and the outputs before any run, runs the emulations on a local
process pool or a Dask cluster, and writes the table (Parquet or CSV, one row per run) and
optionally the summary figure (:mod:`rptcal.report.sweep_plot`). A run that fails is a row with
``status = "failed"``; a bad sweep file writes nothing.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from rptcal.commands.outputs import check_outputs
from rptcal.console import info, warn
from rptcal.io.atomic import atomic_write
from rptcal.options import Sweep as SweepOptions
from rptcal.report.figure_file import write_figure

__all__ = ["sweep", "TABLE_SUFFIXES"]

#: Suffixes of the sweep table.
TABLE_SUFFIXES = (".parquet", ".pq", ".csv")


def _write_table(frame, path: Path, meta: dict, force: bool) -> None:
    with atomic_write(path, force=force) as tmp:
        if path.suffix.lower() == ".csv":
            frame.to_csv(tmp, index=False)
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        md = dict(table.schema.metadata or {})
        md[b"rptcal"] = json.dumps(meta).encode()
        pq.write_table(table.replace_schema_metadata(md), tmp)


def sweep(sweep_file: str | os.PathLike, *, output: str | os.PathLike,
          jobs: int | None = SweepOptions.jobs, scheduler: str | None = SweepOptions.scheduler,
          plot: str | os.PathLike | None = None, force: bool = False,
          progress: bool = True) -> dict:
    """Run the emulations of a sweep file and write one row per run.

    Parameters
    ----------
    sweep_file : path
        The sweep file (TOML, :mod:`rptcal.sweep`).
    output : path
        The table, ``.parquet`` (with the sweep in the schema metadata under ``rptcal``) or
        ``.csv``.
    jobs : int, optional
        Worker processes of the local pool [default: the usable cores].
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask distributed scheduler: run there instead.
    plot : path, optional
        The summary figure (``.png``, ``.pdf``, ``.svg``…).
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show progress on stderr.

    Returns
    -------
    dict
        ``output``, ``runs``, ``failed``, ``seconds`` (wall time of the runs) [s],
        ``rows_per_second`` [1/s], ``scheduler`` (``"local"`` or the address), ``jobs``,
        ``plot``.

    Raises
    ------
    ConfigError, InputError, OutputExistsError
        One line naming the file and the key; nothing is written.
    """
    from rptcal.sweep import check_bundle, load_sweep, rows_frame, run_sweep

    SweepOptions(jobs=jobs, scheduler=scheduler)            # checks the options
    sw = load_sweep(sweep_file)
    out_path, plot_path, plot_fmt = check_outputs(output, plot, force, sw.inputs,
                                                  suffixes=TABLE_SUFFIXES,
                                                  written="a table (.parquet or .csv)")
    check_bundle(sw)
    if sw.mc_n and sw.plant is None:
        warn(f"{sw.source}: Monte-Carlo without 'plant': the plant is the bundle's nominal rig, "
             "so the draws show the effect of the uncertainty around the bundle's own values")
    from rptcal.cores import usable_cores
    from rptcal.integrator import kernel_cache_cold

    n_jobs = usable_cores() if jobs is None else int(jobs)
    n_pool = min(n_jobs, sw.n_runs)
    where = scheduler or (f"a local pool of {n_pool} processes" if n_pool > 1 else "this process")
    info(f"{sw.source}: {sw.n_runs} runs ({len(sw.scenarios)} scenario(s) × {sw.n_points} grid "
         f"point(s) × {max(sw.mc_n, 1)} draw(s)) on {where}")
    if kernel_cache_cold("closed_loop"):
        info("sweep: the emulator kernels are not compiled yet; each worker compiles them on "
             "its first run (30–50 s on two cores, once after an install or update)")
    start = time.perf_counter()
    rows = run_sweep(sw, jobs=n_jobs, scheduler=scheduler, progress=progress)
    seconds = time.perf_counter() - start
    frame = rows_frame(rows)
    failed = int((frame["status"] != "ok").sum())

    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.sweep_plot import plot_sweep

        keys = (["scenario"] if len(sw.scenarios) > 1 else []) + list(sw.grid)
        figure_bytes = write_figure(plot_sweep(frame, keys, bool(sw.mc_n)), fmt=plot_fmt, dpi=120)

    meta = {"sweep": str(sw.source), "bundle": sw.bundle, "scenarios": list(sw.scenarios),
            "plant": sw.plant, "grid": sw.grid, "monte_carlo": {
                "n": sw.mc_n, "seed": sw.mc_seed, "std": sw.mc_std,
                "dtc_residual": sw.dtc_residual} if sw.mc_n else None,
            "description": sw.description}
    _write_table(frame, out_path, meta, force)
    if figure_bytes is not None:
        write_figure(figure_bytes, plot_path, force=force)
    info(f"wrote {out_path} ({len(frame)} rows, {failed} failed)"
         + (f" and {plot_path}" if plot_path else "") + f" in {seconds:.1f} s")
    if failed:
        first = frame.loc[frame["status"] != "ok"].iloc[0]
        warn(f"{failed} of {len(frame)} runs failed; the first, run {int(first['run'])}: "
             f"{first['error']}")
    return {"output": str(out_path), "runs": int(len(frame)), "failed": failed,
            "seconds": seconds, "rows_per_second": len(frame) / seconds if seconds > 0 else None,
            "scheduler": scheduler or "local", "jobs": None if scheduler else
            min(n_jobs, sw.n_runs), "plot": str(plot_path) if plot_path else None}
