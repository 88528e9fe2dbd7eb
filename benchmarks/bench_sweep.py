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
running cluster would be). The bundle is built from the synthetic rig's ground truth
(``tests/test_runtime_helpers.py``) in a temporary folder.

Usage: ``python benchmarks/bench_sweep.py [--runs N] [--jobs J] [--json] [--check]``;
``--check`` exits with status 1 when a target is missed.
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=TOTAL_RUNS,
                    help="runs to make (≤ 1000, rounded up to a sub-grid; the rest is "
                    "extrapolated)")
    ap.add_argument("--jobs", type=int, default=2, help="pool processes and Dask workers")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args()
    runs = max(1, min(TOTAL_RUNS, args.runs))

    from distributed import LocalCluster

    from rptcal.sweep import load_sweep, rows_frame, run_sweep

    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        sw = load_sweep(make_sweep(Path(tmp), runs))
        n = sw.n_runs
        # warm the kernel cache once (a cold cache would time the compiler in every worker)
        run_sweep(load_sweep(make_sweep(Path(tmp) / "warm", 1)), jobs=1, progress=False)

        start = time.perf_counter()
        pool_rows = run_sweep(sw, jobs=args.jobs, progress=False)
        pool_s = time.perf_counter() - start

        with LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            start = time.perf_counter()
            dask_rows = run_sweep(sw, scheduler=cluster.scheduler_address, progress=False)
            dask_s = time.perf_counter() - start

    a, b = rows_frame(pool_rows), rows_frame(dask_rows)
    cols = [c for c in a.columns if not c.startswith("timing.")]
    same = a[cols].equals(b[cols])
    failed = int((a["status"] != "ok").sum())
    us = float(a["timing.us_per_step"].median())
    scale = TOTAL_RUNS / n
    out = {"runs": n, "failed": failed, "jobs": args.jobs, "scenario_s": 20.0,
           "pool_s": pool_s, "dask_s": dask_s, "pool_s_per_run": pool_s / n,
           "pool_s_1000": pool_s * scale, "dask_s_1000": dask_s * scale,
           "ratio_dask_pool": dask_s / pool_s, "same_rows": bool(same),
           "kernel_us_per_step_median": us,
           "targets": {"pool_s_1000": POOL_TARGET_S, "ratio_dask_pool": DASK_RATIO_TARGET}}
    ok = (out["pool_s_1000"] <= POOL_TARGET_S and out["ratio_dask_pool"] <= DASK_RATIO_TARGET
          and same and not failed)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"sweep of {n} runs of 20 s on {args.jobs} cores ({failed} failed; rows "
              f"{'identical' if same else 'DIFFERENT'} on the pool and on Dask)")
        print(f"  local pool: {pool_s:8.2f} s  ({pool_s / n * 1e3:.1f} ms per run"
              + (f"; {out['pool_s_1000']:.1f} s for 1000 runs, extrapolated" if n != TOTAL_RUNS
                 else "") + f")  target ≤ {POOL_TARGET_S:g} s for 1000")
        print(f"  Dask      : {dask_s:8.2f} s  ({dask_s / n * 1e3:.1f} ms per run"
              + (f"; {out['dask_s_1000']:.1f} s for 1000 runs, extrapolated" if n != TOTAL_RUNS
                 else "") + ")")
        print(f"  ratio Dask/pool: {out['ratio_dask_pool']:.3f}  target ≤ {DASK_RATIO_TARGET:g}")
        print(f"  closed-loop kernel: {us:.2f} µs per step (median over the runs)")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
