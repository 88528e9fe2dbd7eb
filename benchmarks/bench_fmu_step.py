"""Benchmark: one sample through the FMU (``bundle export --format fmu``, issue #17) against the C step.

What an FMI master pays per 1 ms sample: ``fmi2SetReal`` (ω1, ω2), ``fmi2DoStep`` (one sample)
and ``fmi2GetReal`` (τ*1, τ*2), through the FMU's host binary loaded with ``dlopen``. The baseline
is the C step itself (``rptcal_step``, compiled from the FMU's own ``sources/`` into the same
driver). Both loops run in one C driver (written and compiled here, ``cc -std=c99 -O2
-ffp-contract=off``) on the speeds of ``datasets/scenarios/pump.toml`` run in closed loop against
``datasets/plant.toml``; each call is timed with ``clock_gettime(CLOCK_MONOTONIC)``, the clock's
own cost subtracted. Each figure is the median of ``--repeat`` runs; the ratio is FMU / C step.
The driver also checks that the FMU's outputs after sample k are the C step's outputs of
sample k (bit for bit).

Usage: ``python benchmarks/bench_fmu_step.py [BUNDLE] [--repeat K] [--json]``; the bundle
defaults to the newest ``bundles/*.h5``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "datasets" / "scenarios" / "pump.toml"
PLANT = ROOT / "datasets" / "plant.toml"

DRIVER = r"""
#define _POSIX_C_SOURCE 200112L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
#include "rptcal_emulator.h"
#include "rptcal_fmu_vars.h"

static rptcal_emulator emu;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "%s [%s] %d: %s\n", name, category, (int)status, message);
}

typedef fmi2Component (*instantiate_f)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*setup_f)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                              fmi2Real);
typedef fmi2Status (*call_f)(fmi2Component);
typedef fmi2Status (*real_f)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*set_real_f)(fmi2Component, const fmi2ValueReference *, size_t,
                                 const fmi2Real *);
typedef fmi2Status (*step_f)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*free_f)(fmi2Component);

/* a function of the FMU's library (through a union: ISO C has no object-to-function cast) */
#define LOAD(T, var, name) T var; { union { void *p; T f; } u_; u_.p = dlsym(lib, name); \
    var = u_.f; if (var == NULL) return 2; }

/* driver LIB GUID FALLHEAD INPUT OUTPUT: INPUT n rows of (omega1, omega2); OUTPUT per row the
 * time of the C step [ns], of the FMU sample [ns] and the largest |difference| of the setpoints
 * (FMU after sample k - C step k); the clock's cost (median of 1001 reads) on stdout. */
int main(int argc, char **argv)
{
    void *lib;
    FILE *f;
    long n, k;
    double *in, *out, t0, t1, clock_ns[1001], fallhead, dt;
    rptcal_output o;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference vin[2] = {RPTCAL_FMU_VR_OMEGA1, RPTCAL_FMU_VR_OMEGA2};
    fmi2ValueReference vout[2] = {RPTCAL_FMU_VR_TAU_SET1, RPTCAL_FMU_VR_TAU_SET2};
    fmi2ValueReference vfall = RPTCAL_FMU_VR_FALLHEAD;
    fmi2Real got[2];
    fmi2Component c;
    if (argc != 6) return 1;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) return 2;
    fallhead = atof(argv[3]);
    f = fopen(argv[4], "rb");
    if (f == NULL) return 1;
    fseek(f, 0, SEEK_END);
    n = ftell(f) / (long)(2 * sizeof(double));
    fseek(f, 0, SEEK_SET);
    in = malloc((size_t)n * 2 * sizeof(double));
    out = malloc((size_t)n * 3 * sizeof(double));
    if (in == NULL || out == NULL || fread(in, sizeof(double), (size_t)n * 2, f) != (size_t)n * 2)
        return 1;
    fclose(f);
    for (k = 0; k < 1001; k++) {
        t0 = now_ns();
        t1 = now_ns();
        clock_ns[k] = t1 - t0;
    }
    /* the C step */
    if (rptcal_init(&emu, RPTCAL_PUMP, fallhead) != 0) return 3;
    rptcal_reset(&emu, in[0], in[1], 1);
    for (k = 0; k < n; k++) {
        t0 = now_ns();
        rptcal_step(&emu, in[2 * k], in[2 * k + 1], NULL, NULL, &o);
        t1 = now_ns();
        out[3 * k] = t1 - t0;
        out[3 * k + 2] = o.tau_set1;   /* kept for the comparison below */
        out[3 * k + 1] = o.tau_set2;
    }
    /* the FMU */
    {
        LOAD(instantiate_f, instantiate, "fmi2Instantiate")
        LOAD(setup_f, setup, "fmi2SetupExperiment")
        LOAD(call_f, enter_init, "fmi2EnterInitializationMode")
        LOAD(call_f, exit_init, "fmi2ExitInitializationMode")
        LOAD(set_real_f, set_real, "fmi2SetReal")
        LOAD(real_f, get_real, "fmi2GetReal")
        LOAD(step_f, do_step, "fmi2DoStep")
        LOAD(call_f, terminate, "fmi2Terminate")
        LOAD(free_f, free_instance, "fmi2FreeInstance")
        dt = rptcal_dt();
        c = instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (c == NULL) return 4;
        if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 4;
        if (enter_init(c) != fmi2OK) return 4;
        if (set_real(c, &vfall, 1, &fallhead) != fmi2OK) return 4;
        if (set_real(c, vin, 2, in) != fmi2OK) return 4;
        if (exit_init(c) > fmi2Warning) return 4;
        for (k = 0; k < n; k++) {
            double d1, d2;
            t0 = now_ns();
            set_real(c, vin, 2, in + 2 * k);
            do_step(c, (double)k * dt, dt, fmi2True);
            get_real(c, vout, 2, got);
            t1 = now_ns();
            d1 = got[0] - out[3 * k + 2];
            d2 = got[1] - out[3 * k + 1];
            out[3 * k + 1] = t1 - t0;
            out[3 * k + 2] = (d1 < 0 ? -d1 : d1) > (d2 < 0 ? -d2 : d2) ? (d1 < 0 ? -d1 : d1)
                                                                       : (d2 < 0 ? -d2 : d2);
        }
        terminate(c);
        free_instance(c);
    }
    f = fopen(argv[5], "wb");
    if (f == NULL || fwrite(out, sizeof(double), (size_t)n * 3, f) != (size_t)n * 3) return 1;
    fclose(f);
    {
        int i, j;
        for (i = 1; i < 1001; i++) {
            double v = clock_ns[i];
            for (j = i; j > 0 && clock_ns[j - 1] > v; j--) clock_ns[j] = clock_ns[j - 1];
            clock_ns[j] = v;
        }
        printf("%.1f\n", clock_ns[500]);
    }
    return 0;
}
"""


def _bundle(arg: str | None) -> Path:
    if arg is not None:
        return Path(arg)
    found = sorted((ROOT / "bundles").glob("*-v[0-9]*.h5"))
    if not found:
        sys.exit("error: no bundle in bundles/ (run make demo, or give one)")
    return found[-1]


def _speeds(bundle: Path):
    import rptcal.bundle as B
    from rptcal.runtime.params import EmulatorParams
    from rptcal.runtime.plant_file import load_plant
    from rptcal.runtime.scenario import load_scenario
    from rptcal.runtime.simulate import simulate

    sc = load_scenario(SCENARIO)
    params = EmulatorParams.from_bundle(B.load(bundle), sc.mode, sc.fallhead)
    run = simulate(sc, params, load_plant(PLANT), progress=False)
    return np.column_stack([np.asarray(run["omega1"], float),
                            np.asarray(run["omega2"], float)]), sc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", nargs="?")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from rptcal.codegen.c_export import LIBRARY_SOURCES
    from rptcal.codegen.fmi.host_build import find_compiler, fmi2_headers
    from rptcal.codegen.fmu import write_fmu

    cmd, given = find_compiler()
    if cmd is None:
        sys.exit(f"error: no C compiler ({given!r}; set CC)")
    bundle = _bundle(args.bundle)
    rows, sc = _speeds(bundle)
    work = Path(tempfile.mkdtemp(prefix="bench-fmu-step-"))
    try:
        fmu, warnings = write_fmu(bundle, work / "emulator.fmu", mode="pump", fallhead=sc.fallhead)
        if warnings:
            sys.exit(f"error: {warnings[0]}")
        unz = work / "fmu"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(unz)
        lib = next((unz / "binaries").glob("*/*"))
        import xml.etree.ElementTree as ET

        guid = ET.parse(unz / "modelDescription.xml").getroot().get("guid")
        src = unz / "sources"
        (src / "driver.c").write_text(DRIVER)
        exe = work / "driver"
        include, _ = fmi2_headers()
        subprocess.run([*cmd, "-std=c99", "-O2", "-ffp-contract=off", "-I", str(src), "-I",
                        str(include), str(src / "driver.c"),
                        *(str(src / n) for n in LIBRARY_SOURCES), "-o", str(exe), "-lm", "-ldl"],
                       check=True)
        inp = work / "in.bin"
        rows.astype("<f8").tofile(inp)
        c_runs, f_runs, clock, diff = [], [], [], 0.0
        for _ in range(args.repeat):
            done = subprocess.run([str(exe), str(lib), guid, repr(sc.fallhead), str(inp),
                                   str(work / "o")], capture_output=True, text=True, check=True)
            clock.append(float(done.stdout))
            out = np.fromfile(work / "o", dtype="<f8").reshape(-1, 3)
            c_runs.append(np.maximum(out[:, 0] - clock[-1], 0.0) / 1e3)
            f_runs.append(np.maximum(out[:, 1] - clock[-1], 0.0) / 1e3)
            diff = max(diff, float(out[:, 2].max()))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def med(runs):
        return statistics.median(float(np.median(r)) for r in runs)

    def pct(runs, q):
        return statistics.median(float(np.percentile(r, q)) for r in runs)

    res = {"bundle": str(bundle), "steps": int(len(rows)), "repeat": args.repeat,
           "c_step_median_us": med(c_runs), "fmu_sample_median_us": med(f_runs),
           "fmu_sample_p99_us": pct(f_runs, 99), "clock_overhead_ns": statistics.median(clock),
           "max_setpoint_difference_nm": diff}
    res["ratio_fmu_to_c"] = res["fmu_sample_median_us"] / res["c_step_median_us"]
    res["wrapper_overhead_us"] = res["fmu_sample_median_us"] - res["c_step_median_us"]
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"bundle {bundle.name}: pump.toml, {res['steps']} samples, median of "
              f"{args.repeat} runs")
        print(f"C step (rptcal_step):                      median {res['c_step_median_us']:.3f} µs")
        print(f"FMU sample (SetReal + DoStep + GetReal):   median "
              f"{res['fmu_sample_median_us']:.3f} µs, p99 {res['fmu_sample_p99_us']:.3f} µs")
        print(f"ratio FMU / C step: {res['ratio_fmu_to_c']:.2f}× (wrapper "
              f"{res['wrapper_overhead_us']:+.3f} µs); largest setpoint difference "
              f"{diff:.3g} N·m")
    return 0 if diff == 0.0 else 1


if __name__ == "__main__":
    sys.exit(main())
