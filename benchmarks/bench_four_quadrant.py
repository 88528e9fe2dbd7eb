"""Benchmark: the step API through zero speed and flow (issue #16; target median ≤ 5 µs).

Replays the measured speeds of the shipped pump-trip and load-rejection scenarios (simulated once
against the shipped plant) through :meth:`rptcal.runtime.Emulator.step`, one call per sample, on
the newest shipped bundle (``make demo`` writes it; it has four-quadrant tables), and reports the
median and 99.9th percentile per call, separately for the samples inside the stability limits
(C_h/η tables) and outside them (four-quadrant tables), and the ratio between the two.

Usage: ``python benchmarks/bench_four_quadrant.py [--repeat K] [--bundle PATH]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _speeds(bundle, plant, name):
    from rptcal.runtime.params import EmulatorParams
    from rptcal.runtime.scenario import load_scenario
    from rptcal.runtime.simulate import simulate

    sc = load_scenario(ROOT / "datasets" / "scenarios" / name)
    params = EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead)
    run = simulate(sc, params, plant, progress=False)
    return params, run["omega1"], run["omega2"]


def _replay(params, w1, w2):
    from rptcal.runtime import Emulator

    emu = Emulator(params)
    emu.reset(float(w1[0]), float(w2[0]), bumpless=True)
    n = w1.size
    times = np.empty(n)
    lam = np.empty((n, 3))
    clock = time.perf_counter_ns
    step = emu.step
    for k in range(n):
        a, b = float(w1[k]), float(w2[k])
        t0 = clock()
        _, _, st = step(a, b)
        times[k] = clock() - t0
        lam[k] = (st.lambda1, st.lambda2, st.zeta) if (st.Q > 0.0 and a > 0.0 and b > 0.0) \
            else (np.nan, np.nan, np.nan)
    tables = params.tables      # the C_h/η tables' limits: the runtime's choice of path
    outside = np.array([not (np.all(np.isfinite(v)) and tables.inside(*v)) for v in lam])
    return times * 1e-3, outside


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bundle", type=Path, default=None)
    args = ap.parse_args()
    import rptcal.bundle as B
    from rptcal.runtime.plant_file import load_plant

    path = args.bundle or max((ROOT / "bundles").glob("*.h5"), key=lambda p: p.stat().st_mtime)
    bundle = B.load(path)
    plant = load_plant(ROOT / "datasets" / "plant.toml")
    print(f"bundle {path.name}; median of {args.repeat} replays")
    for name in ("pump-trip.toml", "load-rejection.toml"):
        params, w1, w2 = _speeds(bundle, plant, name)
        if params.tables.four_quadrant is None:
            raise SystemExit(f"{path}: no four-quadrant tables (run make demo first)")
        _replay(params, w1[:2000], w2[:2000])                 # warm-up (compilation)
        med_in, med_out, p_in, p_out = [], [], [], []
        for _ in range(args.repeat):
            t, out = _replay(params, w1, w2)
            med_in.append(np.median(t[~out]))
            p_in.append(np.percentile(t[~out], 99.9))
            if out.any():
                med_out.append(np.median(t[out]))
                p_out.append(np.percentile(t[out], 99.9))
        mi, mo = statistics.median(med_in), statistics.median(med_out) if med_out else float("nan")
        print(f"{name}: {w1.size} steps, {100 * np.mean(out):.0f} % outside the stability limits; "
              f"step median inside {mi:.2f} µs (p99.9 {statistics.median(p_in):.1f}), outside "
              f"{mo:.2f} µs (p99.9 {statistics.median(p_out) if p_out else float('nan'):.1f}); "
              f"outside/inside {mo / mi:.2f}×; target median ≤ 5 µs: "
              f"{'met' if max(mi, mo) <= 5.0 else 'MISSED'}")


if __name__ == "__main__":
    main()
