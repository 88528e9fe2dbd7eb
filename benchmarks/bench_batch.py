"""Benchmark: batch steps (issue 18 item 4) against one emulator, or one run, at a time.

Two comparisons, each timed alternately ``--repeat`` times in one process on one core, medians:

* **step API** — N emulators (``--emulators``, different observer bandwidths) stepped for
  ``--samples`` samples: one :meth:`rptcal.runtime.Emulator.step` call per emulator and sample,
  against one :meth:`rptcal.runtime.batch.EmulatorBatch.step` call per sample for all N;
* **closed loop** — ``--runs`` closed-loop runs of the 20 s pump case
  (``datasets/scenarios/pump.toml`` against ``datasets/plant.toml``, different PI gains): one
  :func:`rptcal.runtime.simulate.simulate` per run, against
  :func:`rptcal.runtime.batch.simulate_batch` for all of them (both whole: set-up, loop, Run);
  and the loops alone (:func:`~rptcal.runtime.simulate.run_loop` per run against
  :func:`~rptcal.runtime.batch.run_loops`).

Throughput is "× real time per core": simulated emulator-seconds per wall second (N emulators
stepped for 1 s of samples count N s). Targets (issue 18): batch ≥ 5× the per-run throughput of
one at a time, and ≥ 5000× real time per core. Each result is checked against the one-at-a-time
result, bit for bit. The bundle is built from the synthetic rig's ground truth
(``tests/test_runtime_helpers.py``) in a temporary folder.

Usage: ``python benchmarks/bench_batch.py [--emulators N] [--samples K] [--runs M]
[--repeat R] [--json] [--check]``; ``--check`` exits with status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

from bench_sweep import sources_stamp  # this folder is on sys.path when a benchmark runs

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "datasets" / "scenarios" / "pump.toml"
PLANT = ROOT / "datasets" / "plant.toml"
RATIO_TARGET = 5.0             # batch / one at a time, per-run throughput
REALTIME_TARGET = 5000.0       # batch, × real time per core


def _step_api(params, n: int, samples: int, repeat: int) -> dict:
    import numpy as np

    from rptcal.runtime import Emulator, EmulatorOptions
    from rptcal.runtime.batch import EmulatorBatch

    options = [EmulatorOptions(observer_bandwidth=8.0 + 8.0 * i / max(1, n - 1))
               for i in range(n)]
    rng = np.random.default_rng(3)
    w1 = 120.0 + 0.3 * rng.standard_normal((samples, n))
    w2 = 114.0 + 0.3 * rng.standard_normal((samples, n))
    dt = options[0].dt
    single_s, batch_s = [], []
    same = True
    for _ in range(repeat):
        emus = [Emulator(params, o) for o in options]
        for i, e in enumerate(emus):
            e.reset(float(w1[0, i]), float(w2[0, i]), bumpless=True)
        rows1, cols1 = w1.tolist(), w2.tolist()
        got = np.empty((samples, n))
        start = time.perf_counter()
        for k in range(samples):
            a, b = rows1[k], cols1[k]
            for i, e in enumerate(emus):
                got[k, i] = e.step(a[i], b[i])[0]
        single_s.append(time.perf_counter() - start)

        batch = EmulatorBatch([Emulator(params, o) for o in options])
        batch.reset(w1[0], w2[0], bumpless=True)
        out = np.empty((samples, n))
        start = time.perf_counter()
        for k in range(samples):
            out[k] = batch.step(w1[k], w2[k])[0]
        batch_s.append(time.perf_counter() - start)
        same = same and bool(np.array_equal(got, out))
    t1, tb = median(single_s), median(batch_s)
    sim = n * samples * dt                  # emulator-seconds
    return {"emulators": n, "samples": samples, "single_s": t1, "batch_s": tb,
            "single_us_per_emulator_step": t1 / (n * samples) * 1e6,
            "batch_us_per_emulator_step": tb / (n * samples) * 1e6,
            "single_realtime": sim / t1, "batch_realtime": sim / tb, "ratio": t1 / tb,
            "same": same, "times_single_s": single_s, "times_batch_s": batch_s}


def _closed_loop(params, runs: int, repeat: int) -> dict:
    import importlib

    import numpy as np

    from rptcal.runtime.batch import run_loops, simulate_batch
    from rptcal.runtime.plant import SpeedController
    from rptcal.runtime.plant_file import load_plant
    from rptcal.runtime.scenario import load_scenario

    sim = importlib.import_module("rptcal.runtime.simulate")
    sc = load_scenario(SCENARIO)
    plant = load_plant(PLANT)
    cases = []
    for i in range(runs):
        kp = 6.0 + 4.0 * i / max(1, runs - 1)
        c1 = SpeedController(kp, sc.pmsm[0].ki, sc.pmsm[0].torque_max)
        cases.append((dataclasses.replace(sc, pmsm=(c1, sc.pmsm[1])), params, plant))
    sim.simulate(*cases[0], progress=False)                # compile / load the kernels
    simulate_batch(cases[:1])
    t_one, t_batch, k_one, k_batch = [], [], [], []
    same = True
    for _ in range(repeat):
        cache: dict = {}
        start = time.perf_counter()
        singles = [sim.simulate(*c, progress=False, pack_cache=cache) for c in cases]
        t_one.append(time.perf_counter() - start)
        cache = {}
        start = time.perf_counter()
        batched = simulate_batch(cases, pack_cache=cache)
        t_batch.append(time.perf_counter() - start)
        same = same and all(np.array_equal(a.data[k], b.data[k]) for a, b in
                            zip(singles, batched, strict=True) for k in a.data)
        setups = [sim.prepare_loop(*c, pack_cache=cache) for c in cases]
        k_one.append(sum(sim.run_loop(s) for s in setups))
        setups = [sim.prepare_loop(*c, pack_cache=cache) for c in cases]
        k_batch.append(run_loops(setups))
    simulated = runs * sc.duration
    m = {k: median(v) for k, v in (("one", t_one), ("batch", t_batch), ("k_one", k_one),
                                   ("k_batch", k_batch))}
    return {"runs": runs, "duration_s": sc.duration, "dt": sc.dt,
            "one_s": m["one"], "batch_s": m["batch"],
            "one_realtime": simulated / m["one"], "batch_realtime": simulated / m["batch"],
            "ratio": m["one"] / m["batch"],
            "kernel_one_s": m["k_one"], "kernel_batch_s": m["k_batch"],
            "kernel_one_realtime": simulated / m["k_one"],
            "kernel_batch_realtime": simulated / m["k_batch"],
            "kernel_ratio": m["k_one"] / m["k_batch"],
            "kernel_us_per_step": m["k_batch"] / (runs * sc.n_steps) * 1e6,
            "same": same, "times_one_s": t_one, "times_batch_s": t_batch}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--emulators", type=int, default=64, help="emulators of the step batch")
    ap.add_argument("--samples", type=int, default=2000, help="samples of the step comparison")
    ap.add_argument("--runs", type=int, default=8, help="closed-loop runs of the batch")
    ap.add_argument("--repeat", type=int, default=3, help="timings of each variant (medians)")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args()

    sys.path.insert(0, str(ROOT / "tests"))
    from test_runtime_helpers import truth_bundle

    from rptcal.bundle import load
    from rptcal.integrator import kernel_backend
    from rptcal.runtime import EmulatorParams

    stamp = sources_stamp()
    truth = json.loads((ROOT / "datasets" / "truth.json").read_text())
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        bundle = truth_bundle(Path(tmp) / "bundle", truth, "shaft")
        params = EmulatorParams.from_bundle(load(bundle), "pump", 5.0)
    repeat = max(1, args.repeat)
    step = _step_api(params, max(1, args.emulators), max(10, args.samples), repeat)
    loop = _closed_loop(params, max(1, args.runs), repeat)
    changed = sources_stamp() != stamp
    out = {"backend": kernel_backend(), "repeat": repeat, "sources_changed": changed,
           "step_api": step, "closed_loop": loop,
           "targets": {"ratio": RATIO_TARGET, "realtime_per_core": REALTIME_TARGET}}
    ok = (step["same"] and loop["same"] and min(step["ratio"], loop["ratio"]) >= RATIO_TARGET
          and min(step["batch_realtime"], loop["batch_realtime"]) >= REALTIME_TARGET)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"batch steps ({out['backend']}, one core, medians of {repeat}; results "
              f"{'identical' if step['same'] and loop['same'] else 'DIFFERENT'} to one at a time)")
        print(f"  step API, {step['emulators']} emulators × {step['samples']} samples:")
        print(f"    one at a time: {step['single_us_per_emulator_step']:7.2f} µs per emulator step "
              f"({step['single_realtime']:8.0f}× real time)")
        print(f"    batch        : {step['batch_us_per_emulator_step']:7.2f} µs per emulator step "
              f"({step['batch_realtime']:8.0f}× real time)   ratio {step['ratio']:.2f}")
        print(f"  closed loop, {loop['runs']} runs of {loop['duration_s']:g} s (set-up, loop, "
              "Run):")
        print(f"    one at a time: {loop['one_s']:7.3f} s ({loop['one_realtime']:6.0f}× real time)")
        print(f"    batch        : {loop['batch_s']:7.3f} s ({loop['batch_realtime']:6.0f}× real "
              f"time)   ratio {loop['ratio']:.2f}")
        print(f"    loops alone  : {loop['kernel_one_s']:7.3f} s one at a time, "
              f"{loop['kernel_batch_s']:.3f} s batched (ratio {loop['kernel_ratio']:.2f}; "
              f"{loop['kernel_us_per_step']:.2f} µs per step)")
        if changed:
            print("  warning: rptcal's sources changed during the benchmark (timings not "
                  "comparable)")
        print(f"  targets: ratio ≥ {RATIO_TARGET:g}, batch ≥ {REALTIME_TARGET:g}× real time per "
              "core")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
