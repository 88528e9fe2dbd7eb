"""Benchmark: ``rptcal sweep`` of 1000 runs of 20 s on the local pool and on Dask (issue 18).

Targets (issue 18, SPEC §7.3):

* 1000 closed-loop runs of a 20 s scenario (``datasets/scenarios/pump.toml``: two speed steps and
  a coast-down, against ``datasets/plant.toml``) in ≤ 60 s on 2 cores with the local process pool;
* the same sweep on a Dask distributed ``LocalCluster`` with two single-threaded worker processes
  on the loopback within 10 % of the pool (ratio Dask/pool ≤ 1.10), with the same rows.

The grid is ``pmsm1.kp`` × ``pmsm1.ki`` × ``pmsm2.kp`` (10 × 10 × 10 for 1000 runs; a scaled
count ``--runs N`` takes the first N grid points and extrapolates to 1000 by the time per run).
Each time is the whole :func:`rptcal.sweep.run_sweep` call: the pool's includes starting its
worker processes, Dask's the workers' first imports (the cluster itself is started before, as a
running cluster would be). The runs go to the workers in chunks (:func:`rptcal.sweep.execute.
chunks`); ``--unchunked`` also times one task per run (the submission before chunking) in the same
session, for the ratio chunked/unchunked, and ``--unbatched`` the pool's chunks with each run on
its own (no batched closed loop). Pool and Dask are timed alternately ``--repeat`` times
and the medians compared (the machine is shared: one pair of timings is noisy). Every variant's
rows must be the same (``timing.*`` aside). The bundle is built from the synthetic rig's ground
truth (``tests/test_runtime_helpers.py``) in a temporary folder.

Usage: ``python benchmarks/bench_sweep.py [--runs N] [--jobs J] [--repeat K] [--unchunked]
[--unbatched] [--quiet-dask] [--json] [--check]``; ``--check`` exits with status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "datasets" / "scenarios" / "pump.toml"
PLANT = ROOT / "datasets" / "plant.toml"
TOTAL_RUNS = 1000
POOL_TARGET_S = 60.0           # 1000 runs of 20 s on 2 cores
DASK_RATIO_TARGET = 1.10       # Dask / pool

#: The Dask settings of docs/sweeps-on-dask.md for compute-bound workers on a small host: Dask's
#: own periodic work (the statistical profiler every 10 ms, the event-loop tick every 20 ms, the
#: memory and system monitors, work stealing) off or slowed. ``--quiet-dask`` times a cluster
#: started with them beside the default one.
QUIET_DASK = {"distributed.worker.profile.enabled": False,
              "distributed.admin.tick.interval": "1s",
              "distributed.admin.system-monitor.interval": "5s",
              "distributed.worker.memory.monitor-interval": "5s",
              "distributed.scheduler.work-stealing": False}

KP1 = [6.0 + 0.5 * i for i in range(10)]
KI1 = [100.0 + 15.0 * i for i in range(10)]
KP2 = [16.0 + 1.0 * i for i in range(10)]


def make_sweep(folder: Path, runs: int) -> Path:
    """Write the bundle and a sweep file of ``runs`` grid points (≤ 1000) into ``folder``."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_runtime_helpers import truth_bundle

    truth = json.loads((ROOT / "datasets" / "truth.json").read_text())
    bundle = truth_bundle(folder / "bundle", truth, "shaft")
    # a sub-grid of kp1 x ki1 x kp2 of at least `runs` points (exactly `runs` for 1000, 100, 10…)
    n_kp2 = min(10, runs)
    n_ki1 = min(10, -(-runs // n_kp2))
    n_kp1 = min(10, -(-runs // (n_kp2 * n_ki1)))
    grid = {"pmsm1.kp": KP1[:n_kp1], "pmsm1.ki": KI1[:n_ki1], "pmsm2.kp": KP2[:n_kp2]}
    lines = [f'bundle = "{bundle}"', f'scenario = "{SCENARIO}"', f'plant = "{PLANT}"', "",
             "[grid]"] + [f'"{k}" = {v!r}' for k, v in grid.items()]
    path = folder / "sweep.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def sources_stamp() -> str:
    """A hash of rptcal's Python sources: when another session edits them during the benchmark,
    processes started later compile other kernels (and the cache folder of the old ones goes), so
    the timings and even the rows of the variants are not comparable."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted((ROOT / "rptcal").rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _same(a, b) -> bool:
    cols = [c for c in a.columns if not c.startswith("timing.") or c == "timing.steps"]
    return list(a.columns) == list(b.columns) and a[cols].equals(b[cols])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=TOTAL_RUNS,
                    help="runs to make (≤ 1000, rounded up to a sub-grid; the rest is "
                    "extrapolated)")
    ap.add_argument("--jobs", type=int, default=2, help="pool processes and Dask workers")
    ap.add_argument("--repeat", type=int, default=3, help="timings of each variant (medians)")
    ap.add_argument("--unchunked", action="store_true",
                    help="also time one task per run (no chunks), for the ratio")
    ap.add_argument("--unbatched", action="store_true",
                    help="also time the chunks with every run on its own (no batched closed loop)")
    ap.add_argument("--quiet-dask", action="store_true",
                    help="also time a cluster with the settings of docs/sweeps-on-dask.md")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args()
    runs = max(1, min(TOTAL_RUNS, args.runs))

    from statistics import median

    from distributed import LocalCluster

    from rptcal.sweep import execute, load_sweep, rows_frame, run_sweep

    def unchunked(fn):
        saved = execute.MAX_CHUNK, execute.CHUNKS_PER_WORKER
        execute.MAX_CHUNK, execute.CHUNKS_PER_WORKER = 1, 10**9      # one run per task
        try:
            return fn()
        finally:
            execute.MAX_CHUNK, execute.CHUNKS_PER_WORKER = saved

    def unbatched(fn):
        saved = execute.BATCH_RUNS
        execute.BATCH_RUNS = 1                                         # the workers do as told
        try:
            return fn()
        finally:
            execute.BATCH_RUNS = saved

    times: dict[str, list[float]] = {}
    frames: dict[str, object] = {}
    kernels: dict[str, list[float]] = {}     # per timing: the median kernel wall time per run [s]

    def timed(name, fn):
        start = time.perf_counter()
        rows = fn()
        times.setdefault(name, []).append(time.perf_counter() - start)
        frame = rows_frame(rows)
        frames.setdefault(name, frame)
        kernels.setdefault(name, []).append(float(frame["timing.wall_time"].median()))

    stamp = sources_stamp()
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        sw = load_sweep(make_sweep(Path(tmp), runs))
        n = sw.n_runs
        # warm the kernel cache once (a cold cache would time the compiler in every worker)
        run_sweep(load_sweep(make_sweep(Path(tmp) / "warm", 1)), jobs=1, progress=False)

        def cluster():
            # a fresh cluster per timing: its workers pay their first imports, as the pool's
            return LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True,
                                host="127.0.0.1", dashboard_address=None)

        def quiet_cluster():
            import dask

            with dask.config.set(QUIET_DASK):    # the nannies pass it on to their workers
                return cluster()

        for _ in range(max(1, args.repeat)):
            timed("pool", lambda: run_sweep(sw, jobs=args.jobs, progress=False))
            with cluster() as c:
                timed("dask", lambda: run_sweep(sw, scheduler=c.scheduler_address,
                                                progress=False))
            if args.quiet_dask:
                with quiet_cluster() as c:
                    timed("dask_quiet", lambda: run_sweep(sw, scheduler=c.scheduler_address,
                                                          progress=False))
            if args.unbatched:
                timed("pool_unbatched", lambda: unbatched(
                    lambda: run_sweep(sw, jobs=args.jobs, progress=False)))
            if args.unchunked:
                timed("pool_unchunked", lambda: unchunked(
                    lambda: run_sweep(sw, jobs=args.jobs, progress=False)))
                with cluster() as c:
                    timed("dask_unchunked", lambda: unchunked(
                        lambda: run_sweep(sw, scheduler=c.scheduler_address, progress=False)))

    changed = sources_stamp() != stamp
    a = frames["pool"]
    same = all(_same(a, f) for f in frames.values())
    failed = int((a["status"] != "ok").sum())
    steps = int(a["timing.steps"].iloc[0]) if "timing.steps" in a.columns else 0
    kernel_pool = median(kernels["pool"])
    us = kernel_pool / steps * 1e6 if steps else float("nan")
    scale = TOTAL_RUNS / n
    med = {k: median(v) for k, v in times.items()}
    pool_s, dask_s = med["pool"], med["dask"]
    out = {"runs": n, "failed": failed, "jobs": args.jobs, "scenario_s": 20.0,
           "repeat": max(1, args.repeat), "times_s": times,
           "pool_s": pool_s, "dask_s": dask_s, "pool_s_per_run": pool_s / n,
           "pool_s_1000": pool_s * scale, "dask_s_1000": dask_s * scale,
           "ratio_dask_pool": dask_s / pool_s,
           "ratio_dask_pool_each": [d / p for p, d in zip(times["pool"], times["dask"],
                                                          strict=True)],
           "same_rows": bool(same), "sources_changed": changed, "kernel_us_per_step_median": us,
           "kernel_s_per_run_median": kernel_pool,
           "kernel_s_per_run_median_each": {k: median(v) for k, v in kernels.items()},
           "targets": {"pool_s_1000": POOL_TARGET_S, "ratio_dask_pool": DASK_RATIO_TARGET}}
    if args.quiet_dask:
        out["dask_quiet_s"] = med["dask_quiet"]
        out["dask_quiet_s_1000"] = med["dask_quiet"] * scale
        out["ratio_dask_quiet_pool"] = med["dask_quiet"] / pool_s
        out["ratio_dask_quiet_pool_each"] = [d / p for p, d in zip(times["pool"],
                                                                   times["dask_quiet"], strict=True)]
    if args.unbatched:
        out["pool_unbatched_s"] = med["pool_unbatched"]
        out["ratio_batched_unbatched_pool"] = pool_s / med["pool_unbatched"]
    if args.unchunked:
        out["pool_unchunked_s"] = med["pool_unchunked"]
        out["dask_unchunked_s"] = med["dask_unchunked"]
        out["ratio_dask_pool_unchunked"] = med["dask_unchunked"] / med["pool_unchunked"]
    ok = (out["pool_s_1000"] <= POOL_TARGET_S and out["ratio_dask_pool"] <= DASK_RATIO_TARGET
          and same and not failed)
    if args.json:
        print(json.dumps(out))
    else:
        extra = "" if n == TOTAL_RUNS else " extrapolated"
        print(f"sweep of {n} runs of 20 s on {args.jobs} cores ({failed} failed; rows "
              f"{'identical' if same else 'DIFFERENT'} in every variant); medians of "
              f"{out['repeat']}")
        for name in times:
            t = med[name]
            kern = median(kernels[name]) * 1e3
            print(f"  {name:15s}: {t:8.2f} s  ({t / n * 1e3:.1f} ms per run; {t * scale:.1f} s "
                  f"for 1000 runs{extra}; kernel {kern:.1f} ms per run)  all: "
                  f"{' '.join(f'{x:.2f}' for x in times[name])}")
        print(f"  target: pool ≤ {POOL_TARGET_S:g} s for 1000")
        if changed:
            print("  warning: rptcal's sources changed during the benchmark (workers recompiled; "
                  "timings and rows not comparable)")
        print(f"  ratio Dask/pool: {out['ratio_dask_pool']:.3f} (each: "
              f"{' '.join(f'{r:.3f}' for r in out['ratio_dask_pool_each'])})  target ≤ "
              f"{DASK_RATIO_TARGET:g}")
        if args.quiet_dask:
            print(f"  ratio Dask with the settings of docs/sweeps-on-dask.md/pool: "
                  f"{out['ratio_dask_quiet_pool']:.3f} (each: "
                  f"{' '.join(f'{r:.3f}' for r in out['ratio_dask_quiet_pool_each'])})")
        if args.unbatched:
            print(f"  batched/unbatched pool {out['ratio_batched_unbatched_pool']:.3f}")
        if args.unchunked:
            print(f"  unchunked (one task per run): ratio Dask/pool "
                  f"{out['ratio_dask_pool_unchunked']:.3f}; chunked/unchunked pool "
                  f"{pool_s / med['pool_unchunked']:.3f}, Dask {dask_s / med['dask_unchunked']:.3f}")
        print(f"  closed-loop kernel: {us:.2f} µs per step, {out['kernel_s_per_run_median'] * 1e3:.1f}"
              " ms per run (medians over the runs)")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
