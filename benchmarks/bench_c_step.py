"""Benchmark: the exported C step (``bundle export --format c``, issue #17) against the Python step.

Target: the C step's median ≤ 0.5 µs per call on this machine, no allocation in the step.

The inputs are those of ``datasets/scenarios/pump-trip.toml`` run in closed loop
(:func:`rptcal.runtime.simulate.simulate` against ``datasets/plant.toml``): the run's speeds, shaft
torques and the angles they integrate to, 22 s at 1 kHz, before the trip inside the stability
limits (the C_h/η tables) and after it through zero into reverse flow and rotation (the
four-quadrant lookup). A C driver (written and compiled here with the export's sources, ``cc
-std=c99 -O2``) times every ``rptcal_step`` call with ``clock_gettime(CLOCK_MONOTONIC)``, the
clock's own cost subtracted; the Python step API (:meth:`rptcal.runtime.Emulator.step`, numba or
plain Python) is timed per call on the same inputs in the same invocation. Each figure is the
median of ``--repeat`` runs; the ratio is Python median / C median.

No allocation in the step: the C sources call no allocator at all (the emulator is a struct the
caller provides); this script checks that the linked step objects reference no ``malloc``,
``calloc``, ``realloc`` or ``free`` (``nm -u``).

Usage: ``python benchmarks/bench_c_step.py [BUNDLE] [--repeat K] [--json] [--check]``; the bundle
defaults to the newest ``bundles/*.h5`` with four-quadrant tables. ``--check`` exits 1 when the
target is missed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "datasets" / "scenarios" / "pump-trip.toml"
PLANT = ROOT / "datasets" / "plant.toml"
TARGET_US = 0.5

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "rptcal_emulator.h"

static rptcal_emulator emu;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

/* driver MODE FALLHEAD INPUT OUTPUT: INPUT holds n rows of 6 doubles (omega1, omega2,
 * tau_shaft1, tau_shaft2, theta1, theta2); OUTPUT gets per row the step's time [ns] and
 * tau_set1, tau_set2; the clock's own cost (median of 1001 back-to-back reads) is printed. */
int main(int argc, char **argv)
{
    FILE *f;
    long n, k;
    double *in, *out, t0, t1, clock_ns[1001];
    rptcal_output o;
    if (argc != 5 || rptcal_init(&emu, atoi(argv[1]), atof(argv[2])) != 0) {
        return 1;
    }
    f = fopen(argv[3], "rb");
    if (f == NULL) {
        return 1;
    }
    fseek(f, 0, SEEK_END);
    n = ftell(f) / (long)(6 * sizeof(double));
    fseek(f, 0, SEEK_SET);
    in = malloc((size_t)n * 6 * sizeof(double));
    out = malloc((size_t)n * 3 * sizeof(double));
    if (in == NULL || out == NULL || fread(in, sizeof(double), (size_t)n * 6, f) != (size_t)n * 6) {
        return 1;
    }
    fclose(f);
    for (k = 0; k < 1001; k++) {
        t0 = now_ns();
        t1 = now_ns();
        clock_ns[k] = t1 - t0;
    }
    rptcal_reset(&emu, in[0], in[1], 1);
    for (k = 0; k < n; k++) {
        const double *r = in + 6 * k;
        t0 = now_ns();
        rptcal_step(&emu, r[0], r[1], r + 2, r + 4, &o);
        t1 = now_ns();
        out[3 * k] = t1 - t0;
        out[3 * k + 1] = o.tau_set1;
        out[3 * k + 2] = o.tau_set2;
    }
    f = fopen(argv[4], "wb");
    if (f == NULL || fwrite(out, sizeof(double), (size_t)n * 3, f) != (size_t)n * 3) {
        return 1;
    }
    fclose(f);
    {   /* the median of the clock reads */
        int i, j;
        for (i = 1; i < 1001; i++) {
            double v = clock_ns[i];
            for (j = i; j > 0 && clock_ns[j - 1] > v; j--) {
                clock_ns[j] = clock_ns[j - 1];
            }
            clock_ns[j] = v;
        }
        printf("%.1f\n", clock_ns[500]);
    }
    return 0;
}
"""


def _bundle(arg: str | None) -> Path:
    import rptcal.bundle as B

    if arg is not None:
        return Path(arg)
    for path in sorted((ROOT / "bundles").glob("*-v[0-9]*.h5"), reverse=True):
        t = B.load(path).tables
        if all(m in t and t[m].four_quadrant is not None for m in ("pump", "turbine")):
            return path
    sys.exit("error: no bundle with four-quadrant tables in bundles/ (run make demo, or give one)")


def _inputs(bundle: Path):
    """The pump trip's closed-loop inputs: (n × 6 array, phase mask inside, outside, scenario)."""
    import rptcal.bundle as B
    from rptcal.runtime.params import EmulatorParams
    from rptcal.runtime.plant_file import load_plant
    from rptcal.runtime.scenario import load_scenario
    from rptcal.runtime.simulate import simulate

    sc = load_scenario(SCENARIO)
    params = EmulatorParams.from_bundle(B.load(bundle), sc.mode, sc.fallhead)
    run = simulate(sc, params, load_plant(PLANT), progress=False)
    w1, w2 = np.asarray(run["omega1"], float), np.asarray(run["omega2"], float)
    th = [np.mod(np.cumsum(w) * sc.dt + np.pi, 2 * np.pi) - np.pi for w in (w1, w2)]
    rows = np.column_stack([w1, w2, np.asarray(run["tau1"], float),
                            np.asarray(run["tau2"], float), th[0], th[1]])
    t = np.asarray(run["t"], float)
    inside = t < sc.trip_at
    outside = (np.asarray(run["Q"], float) < 0.0) | (w1 < 0.0) | (w2 < 0.0)
    return rows, inside, outside, sc, params


def _undefined(objects: list[Path]) -> set[str]:
    nm = shutil.which("nm")
    if nm is None:
        return set()
    text = subprocess.run([nm, "-u", *map(str, objects)], capture_output=True, text=True,
                          check=True).stdout
    return {ln.split()[-1].split("@")[0] for ln in text.splitlines() if ln.strip()
            and not ln.endswith(":")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", nargs="?")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()

    from rptcal.codegen.c_export import LIBRARY_SOURCES, write_c_sources
    from rptcal.codegen.c_library import find_compiler
    from rptcal.integrator import kernel_backend
    from rptcal.runtime import Emulator

    cc = find_compiler()
    if cc is None:
        sys.exit("error: no C compiler (set CC or install cc)")
    bundle = _bundle(args.bundle)
    rows, inside, outside, sc, params = _inputs(bundle)
    work = Path(tempfile.mkdtemp(prefix="bench-c-step-"))
    try:
        src = work / "src"
        write_c_sources(bundle, src)
        (src / "driver.c").write_text(DRIVER)
        flags = ["-std=c99", "-O2", "-ffp-contract=off"]
        objects = []
        for name in LIBRARY_SOURCES:
            obj = work / (Path(name).stem + ".o")
            subprocess.run([cc, *flags, "-c", str(src / name), "-o", str(obj)], check=True)
            objects.append(obj)
        exe = work / "driver"
        subprocess.run([cc, *flags, str(src / "driver.c"), *map(str, objects), "-o", str(exe),
                        "-lm"], check=True)
        alloc = _undefined(objects) & {"malloc", "calloc", "realloc", "free"}
        inp = work / "in.bin"
        rows.astype("<f8").tofile(inp)
        c_runs, clock = [], []
        for _ in range(args.repeat):
            done = subprocess.run([str(exe), "0", repr(sc.fallhead), str(inp), str(work / "o")],
                                  capture_output=True, text=True, check=True)
            clock.append(float(done.stdout))
            out = np.fromfile(work / "o", dtype="<f8").reshape(-1, 3)
            c_runs.append(np.maximum(out[:, 0] - clock[-1], 0.0) / 1e3)
        c_set = out[:, 1:]
    finally:
        shutil.rmtree(work, ignore_errors=True)

    py_runs = []
    for _ in range(args.repeat):
        emu = Emulator(params)
        emu.reset(rows[0, 0], rows[0, 1], bumpless=True)
        times = np.empty(len(rows))
        py_set = np.empty((len(rows), 2))
        step, clock_ns = emu.step, time.perf_counter_ns
        for k, r in enumerate(rows.tolist()):
            t0 = clock_ns()
            s1, s2, _ = step(r[0], r[1], tau_shaft1=r[2], tau_shaft2=r[3], theta1=r[4],
                             theta2=r[5])
            times[k] = clock_ns() - t0
            py_set[k] = s1, s2
        py_runs.append(times / 1e3)

    def med(runs, mask=None):
        return statistics.median(float(np.median(r if mask is None else r[mask])) for r in runs)

    def pct(runs, q):
        return statistics.median(float(np.percentile(r, q)) for r in runs)

    res = {
        "bundle": str(bundle), "steps": int(len(rows)), "repeat": args.repeat,
        "c_median_us": med(c_runs), "c_median_inside_us": med(c_runs, inside),
        "c_median_outside_us": med(c_runs, outside), "c_p99_us": pct(c_runs, 99),
        "c_p999_us": pct(c_runs, 99.9), "c_max_us": statistics.median(float(r.max())
                                                                       for r in c_runs),
        "clock_overhead_ns": statistics.median(clock),
        "python_backend": kernel_backend(), "python_median_us": med(py_runs),
        "python_median_inside_us": med(py_runs, inside),
        "python_median_outside_us": med(py_runs, outside),
        "max_setpoint_difference_nm": float(np.max(np.abs(c_set - py_set))),
        "allocator_symbols": sorted(alloc), "target_us": TARGET_US,
        "n_inside": int(inside.sum()), "n_outside": int(outside.sum()),
    }
    res["ratio_python_to_c"] = res["python_median_us"] / res["c_median_us"]
    ok = res["c_median_us"] <= TARGET_US and not alloc
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"bundle {bundle.name}: pump trip, {res['steps']} steps "
              f"({res['n_inside']} inside the stability limits, {res['n_outside']} in reverse "
              f"flow/rotation), median of {args.repeat} runs")
        print(f"C step (rptcal_step):   median {res['c_median_us']:.3f} µs "
              f"(inside {res['c_median_inside_us']:.3f}, outside {res['c_median_outside_us']:.3f}),"
              f" p99 {res['c_p99_us']:.3f}, p99.9 {res['c_p999_us']:.3f}, max "
              f"{res['c_max_us']:.2f} µs  [target median ≤ {TARGET_US} µs: "
              f"{'met' if res['c_median_us'] <= TARGET_US else 'MISSED'}]")
        print(f"Python step API ({res['python_backend']}): median {res['python_median_us']:.3f} µs "
              f"(inside {res['python_median_inside_us']:.3f}, outside "
              f"{res['python_median_outside_us']:.3f})")
        print(f"ratio Python / C: {res['ratio_python_to_c']:.1f}×; largest setpoint difference "
              f"C vs Python {res['max_setpoint_difference_nm']:.3g} N·m; clock overhead "
              f"{res['clock_overhead_ns']:.0f} ns subtracted")
        print("allocation in the step: " + ("none (no allocator symbol in the step's objects)"
                                            if not alloc else f"FOUND {sorted(alloc)}"))
    return 1 if args.check and not ok else 0


if __name__ == "__main__":
    sys.exit(main())
