"""Benchmark: the emulator runtime at 1 kHz (issue 7, SPEC §6).

Targets:

* the offline closed loop (emulator + emulator-rig plant + hydraulic-setup reference model, the
  work of ``rptcal emulate``) at least 100× real time at Δt = 1 ms on one core, i.e. ≤ 10 µs per
  simulated step in total (issue 7), and issue 18's ≥ 1000× real time, i.e. ≤ 1 µs per step;
* the step API (:meth:`rptcal.runtime.Emulator.step`, one call per sample of a real loop):
  median ≤ 5 µs and 99.9th percentile ≤ 50 µs per call, with the load observer (the default)
  fed the speeds alone and fed speeds, shaft torques and angles (SPEC §7.1); the filtered-dω/dt
  estimator is measured beside it for the ratio;
* and, for reference, the ratio to a straightforward scipy emulator step
  (``RegularGridInterpolator`` per table lookup and ``brentq`` per step for the flow), implemented
  here (:class:`ScipyEmulator`).

The emulator is built from the synthetic rig's ground truth (``datasets/truth.json``: the meanline
RPT sampled onto tables, the reference rig's friction, inertia and DTC drive; the paper's rig and
model when the file is absent); the closed loop runs ``datasets/scenarios/pump.toml`` (20 s).
All numbers of one invocation come from the same process (ratios in one run); each is the median
of ``--repeat`` runs. The kernels run compiled when numba is installed; then the plain-Python
numbers are measured too, in a subprocess with ``RPTCAL_JIT=0``.

Usage: ``python benchmarks/bench_emulate.py [--repeat K] [--calls N] [--json] [--check]``;
``--check`` exits with status 1 when a target of the backend in use is missed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "datasets" / "truth.json"
SCENARIO = ROOT / "datasets" / "scenarios" / "pump.toml"
LOOP_TARGET_US = 10.0          # closed loop, per simulated step (issue 7)
LOOP_TARGET_18_US = 1.0        # closed loop, per simulated step (issue 18: ≥ 1000× real time)
STEP_MEDIAN_TARGET_US = 5.0    # step API (issue 12: not slower than before the observer)
STEP_P999_TARGET_US = 50.0


def build(mode: str = "pump", fallhead: float = 5.0):
    """Emulator parameters and plant from the truth (see the module documentation)."""
    from rptcal.dtc import DTCCalibration, DTCErrorMap, build_error_map, invert_error_map
    from rptcal.friction import FrictionTable, LinearFriction
    from rptcal.rig import Rig
    from rptcal.runtime import EmulatorParams, EmulatorRig
    from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT
    from rptcal.synth.rig_model import ReferenceRig
    from rptcal.tables import OperatingPoints, TableSet, build_mode_tables

    if TRUTH.exists():
        truth = json.loads(TRUTH.read_text())
        model, rr = MeanlineRPT.from_truth(truth["cfd"]), ReferenceRig.from_truth(truth)
    else:
        model, rr = MeanlineRPT(), ReferenceRig.default()
    modes = {}
    for m in ("pump", "turbine"):
        z0, z1 = ZETA_RANGE[m]
        lam, zeta = [], []
        for z in np.round(np.arange(z0, z1 + 1e-9, 0.05), 10):
            lo, hi = model.stability_limits(m, z)
            lam.append(np.linspace(lo, hi, 15))
            zeta.append(np.full(15, z))
        lam, zeta = np.concatenate(lam), np.concatenate(zeta)
        c = model.coefficients(m, lam, zeta)
        pts = OperatingPoints(lam, zeta * lam, zeta, c["Ch1"], c["Ch2"], c["eta1"], c["eta2"])
        modes[m] = build_mode_tables(pts, mode=m).tables
    tables = TableSet(modes)
    w = 5.24 * np.arange(1, 31)
    pm = tuple(FrictionTable(w, rr.true_friction("emulator", r, "pmsm", w)) for r in (1, 2))
    T, W = np.meshgrid(np.arange(-200.0, 201.0, 25.0), np.arange(10.0, 151.0, 10.0),
                       indexing="ij")
    cals, emaps = [], []
    for r in (1, 2):
        emap = build_error_map(W.ravel(), T.ravel(), rr.true_dtc_error(r, T, W).ravel())
        target, table = invert_error_map(emap)
        cals.append(DTCCalibration(emap.omega, target, table))
        emaps.append(DTCErrorMap(emap.omega, emap.tau_set, emap.error))
    params = EmulatorParams(
        rig=Rig(), mode=mode, fallhead=fallhead, tables=tables[mode],
        J_a=(rr.hydraulic[0].inertia, rr.hydraulic[1].inertia),
        friction_a=tuple(LinearFriction(rr.hydraulic[i].friction.alpha,
                                        rr.hydraulic[i].friction.beta) for i in (0, 1)),
        J_b=(rr.emulator[0].inertia, rr.emulator[1].inertia), friction_b=pm, dtc=tuple(cals))
    plant = EmulatorRig(J_b=params.J_b, friction_pmsm=pm, error_map=tuple(emaps),
                        drive_lag=4e-3)
    return params, plant


class ScipyEmulator:
    """A straightforward scipy emulator step: RegularGridInterpolator per lookup, brentq per step.

    The same model as the runtime with the quasi-static flow: λ, ζ → C_h, η (the tables with
    their NaN cells filled along λ, since RegularGridInterpolator needs a full grid), the head
    balance solved by ``scipy.optimize.brentq`` on the flow range inside the limits, eq. (3),
    eq. (9) with a backward-difference dω/dt, the DTC calibration and the torque clamp.
    """

    def __init__(self, params) -> None:
        from scipy.interpolate import RegularGridInterpolator

        from rptcal.hydraulics import colebrook_rough

        m, c = params.rig.machine, params.rig.conduit
        self.R, self.A, self.rho, self.g = m.runner_radius, m.runner_area, m.rho, m.g
        self.dh = params.fallhead
        seg = c.segments[0]
        area = 0.25 * math.pi * seg.diameter**2
        f = float(colebrook_rough(c.roughness / seg.diameter))
        self.k_loss = (f * seg.length / seg.diameter + c.k_minor_total) / (2 * self.g * area**2)
        self.p = params
        self.interp = []
        for rt in (params.tables.runner1, params.tables.runner2):
            lam, zeta = rt.Ch.lambda_, rt.Ch.zeta
            ch, eta = (np.array([np.interp(lam, lam[np.isfinite(r)], r[np.isfinite(r)])
                                 for r in tab.values]) for tab in (rt.Ch, rt.eta))
            self.interp.append((RegularGridInterpolator((zeta, lam), ch, bounds_error=False,
                                                        fill_value=None),
                                RegularGridInterpolator((zeta, lam), eta, bounds_error=False,
                                                        fill_value=None),
                                rt.Ch))
        self.cal = [RegularGridInterpolator((d.tau_target, d.omega), d.tau_setpoint,
                                            bounds_error=False, fill_value=None)
                    for d in params.dtc]
        self.prev = None
        self.dt = 1e-3

    def _heads(self, q, w1, w2):
        z = w2 / w1
        out = []
        for (ich, ieta, _), w in zip(self.interp, (w1, w2), strict=True):
            lam = self.R * w * self.A / q
            out.append((float(ich((z, lam))), float(ieta((z, lam)))))
        dyn = 0.5 * (q / self.A) ** 2 / self.g
        return out, dyn

    def step(self, w1, w2):
        from scipy.optimize import brentq

        z = w2 / w1
        ar = self.A * self.R
        lo1, hi1 = self.interp[0][2].limits(z)
        lo2, hi2 = self.interp[1][2].limits(z)
        q_lo, q_hi = max(ar * w1 / hi1, ar * w2 / hi2), min(ar * w1 / lo1, ar * w2 / lo2)

        def balance(q):
            (c1, _), (c2, _) = self._heads(q, w1, w2)[0]
            h = (c1 + c2) * 0.5 * (q / self.A) ** 2 / self.g
            return h - self.dh - self.k_loss * q * q

        q = brentq(balance, q_lo, q_hi)
        coeff, dyn = self._heads(q, w1, w2)
        if self.prev is None:
            self.prev = (w1, w2)
        out = []
        for i, ((ch, eta), w) in enumerate(zip(coeff, (w1, w2), strict=True)):
            tau_h = -self.rho * self.g * q * ch * dyn / (eta * w)
            dw = (w - self.prev[i]) / self.dt
            p = self.p
            tau_r = (tau_h + (p.J_b[i] - p.J_a[i]) * dw + p.friction_b[i](w)
                     - p.friction_a[i](w))
            tau = float(self.cal[i]((tau_r, w)))
            out.append(max(-235.0, min(235.0, tau)))
        self.prev = (w1, w2)
        return out[0], out[1]


def _speeds(n: int) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n)
    return 120.0 + 2.0 * np.sin(2e-3 * k), 114.0 + 1.5 * np.cos(3e-3 * k)


def bench_step_api(params, calls: int, repeat: int, *, estimator: str = "observer",
                   measured: bool = False) -> dict:
    """Per-call wall time of Emulator.step over ``calls`` samples, median over ``repeat`` runs
    (``measured``: with shaft torques and angles as well)."""
    import dataclasses

    from rptcal.runtime import Emulator

    w1, w2 = _speeds(calls)
    w1, w2 = w1.tolist(), w2.tolist()
    if measured:
        params = dataclasses.replace(params, J_im=(0.9, 0.88))
    emu = Emulator(params, estimator=estimator)
    if measured:
        kw = {"tau_shaft1": -120.0, "tau_shaft2": -100.0, "theta1": 0.5, "theta2": 1.0}
        plain = emu.step
        emu.step = lambda a, b: plain(a, b, **kw)  # noqa: E731 - same call shape below
    start = time.perf_counter()
    emu.reset(w1[0], w2[0], bumpless=True)
    emu.step(w1[0], w2[0])
    first = time.perf_counter() - start
    medians, p99, p999 = [], [], []
    clock = time.perf_counter_ns
    for _ in range(repeat):
        emu.reset(w1[0], w2[0], bumpless=True)
        ts = np.empty(calls)
        step = emu.step
        for i in range(calls):
            t0 = clock()
            step(w1[i], w2[i])
            ts[i] = clock() - t0
        medians.append(float(np.median(ts)) / 1e3)
        p99.append(float(np.percentile(ts, 99)) / 1e3)
        p999.append(float(np.percentile(ts, 99.9)) / 1e3)
    return {"calls": calls, "median_us": statistics.median(medians),
            "p99_us": statistics.median(p99), "p999_us": statistics.median(p999),
            "first_call_s": first}


def bench_closed_loop(params, plant, repeat: int, duration: float | None = None) -> dict:
    """Wall time per simulated step of the closed loop (median over ``repeat`` runs)."""
    import dataclasses

    from rptcal.runtime import load_scenario, simulate

    sc = load_scenario(SCENARIO)
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration, release_at=min(sc.release_at,
                                                                       0.75 * duration))
    start = time.perf_counter()
    simulate(dataclasses.replace(sc, duration=10 * sc.dt, release_at=None), params, plant,
             progress=False)
    first = time.perf_counter() - start
    per_step = []
    for _ in range(repeat):
        run = simulate(sc, params, plant, progress=False)
        per_step.append(run.timing()["seconds_per_step"])
    us = statistics.median(per_step) * 1e6
    return {"steps": sc.n_steps, "us_per_step": us, "realtime_factor": sc.dt / (us * 1e-6),
            "first_call_s": first}


def bench_scipy(params, steps: int, repeat: int) -> dict:
    w1, w2 = _speeds(steps)
    times = []
    for _ in range(repeat):
        emu = ScipyEmulator(params)
        t0 = time.perf_counter()
        for a, b in zip(w1.tolist(), w2.tolist(), strict=True):
            emu.step(a, b)
        times.append((time.perf_counter() - t0) / steps)
    return {"steps": steps, "us_per_step": statistics.median(times) * 1e6}


def measure(repeat: int, calls: int, scipy_steps: int, loop_duration: float | None) -> dict:
    from rptcal.console import set_quiet
    from rptcal.integrator import kernel_backend

    set_quiet(True)
    params, plant = build()
    out = {"backend": kernel_backend()}
    if out["backend"] == "numba":
        from rptcal.kernel_cache import aot_module

        # the runtime's entry points from the ahead-of-time module of ``rptcal warmup``
        # (RPTCAL_AOT=0: numba's just-in-time cache)
        out["kernel_form"] = "ahead-of-time module" if aot_module() is not None else \
            "just-in-time cache"
    out["closed_loop"] = bench_closed_loop(params, plant, repeat, loop_duration)
    out["step_api"] = bench_step_api(params, calls, repeat)
    out["step_api_measured"] = bench_step_api(params, calls, repeat, measured=True)
    out["step_api_derivative"] = bench_step_api(params, calls, repeat, estimator="derivative")
    if scipy_steps:
        out["scipy_baseline"] = bench_scipy(params, scipy_steps, repeat)
        base = out["scipy_baseline"]["us_per_step"]
        out["ratio_scipy_to_step_api"] = base / out["step_api"]["median_us"]
        out["ratio_scipy_to_closed_loop_step"] = base / out["closed_loop"]["us_per_step"]
    return out


def _verdicts(res: dict) -> list[tuple[str, bool]]:
    cl = res["closed_loop"]
    out = [(f"closed loop {cl['us_per_step']:.2f} µs/step ≤ {LOOP_TARGET_US:g} µs "
            f"({cl['realtime_factor']:.0f}× real time ≥ 100×)",
            cl["us_per_step"] <= LOOP_TARGET_US),
           (f"closed loop {cl['us_per_step']:.2f} µs/step ≤ {LOOP_TARGET_18_US:g} µs "
            f"(issue 18: ≥ 1000× real time per core)", cl["us_per_step"] <= LOOP_TARGET_18_US)]
    for key, what in (("step_api", "speeds"), ("step_api_measured", "speeds + shaft + angle")):
        sa = res[key]
        out += [(f"step API ({what}) median {sa['median_us']:.2f} µs ≤ "
                 f"{STEP_MEDIAN_TARGET_US:g} µs", sa["median_us"] <= STEP_MEDIAN_TARGET_US),
                (f"step API ({what}) p99.9 {sa['p999_us']:.2f} µs ≤ {STEP_P999_TARGET_US:g} µs",
                 sa["p999_us"] <= STEP_P999_TARGET_US)]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per measurement (median)")
    ap.add_argument("--calls", type=int, default=0, help="step-API calls per run "
                    "[default: 100000 compiled, 20000 interpreted]")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    from rptcal.integrator import kernel_backend

    compiled = kernel_backend() == "numba"
    calls = args.calls or (100_000 if compiled else 20_000)
    if args.child:      # the interpreted numbers, for the report of a compiled run
        print(json.dumps(measure(max(1, args.repeat), calls, 0, 4.0)))
        return 0
    res = measure(args.repeat, calls, 2000, None)
    if compiled:
        env = {**os.environ, "RPTCAL_JIT": "0"}
        child = subprocess.run([sys.executable, __file__, "--child", "--repeat", "3",
                                "--calls", "20000"], capture_output=True, text=True, env=env,
                               check=True)
        res["python_backend"] = json.loads(child.stdout)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        cl, sa = res["closed_loop"], res["step_api"]
        print(f"kernels: {res['backend']}"
              + (f" ({res['kernel_form']})" if "kernel_form" in res else ""))
        print(f"closed loop (emulator + plant + reference model), {cl['steps']} steps of 1 ms: "
              f"{cl['us_per_step']:.2f} µs/step, {cl['realtime_factor']:.0f}× real time "
              f"(first call incl. compile/cache load {cl['first_call_s']:.2f} s)")
        for key, what in (("step_api", "observer, speeds"),
                          ("step_api_measured", "observer, speeds + shaft torque + angle"),
                          ("step_api_derivative", "filtered dω/dt, speeds")):
            sa = res[key]
            print(f"step API ({what}), {sa['calls']} calls: median {sa['median_us']:.2f} µs, p99 "
                  f"{sa['p99_us']:.2f} µs, p99.9 {sa['p999_us']:.2f} µs")
        sa = res["step_api"]
        print(f"ratio observer / filtered dω/dt (median): "
              f"{sa['median_us'] / res['step_api_derivative']['median_us']:.2f}")
        if "scipy_baseline" in res:
            print(f"scipy baseline (RegularGridInterpolator + brentq): "
                  f"{res['scipy_baseline']['us_per_step']:.1f} µs/step = "
                  f"{res['ratio_scipy_to_step_api']:.0f}× the step API, "
                  f"{res['ratio_scipy_to_closed_loop_step']:.0f}× a whole closed-loop step")
        if "python_backend" in res:
            py = res["python_backend"]
            print(f"plain Python kernels (RPTCAL_JIT=0): closed loop "
                  f"{py['closed_loop']['us_per_step']:.1f} µs/step "
                  f"({py['closed_loop']['realtime_factor']:.1f}× real time), step API median "
                  f"{py['step_api']['median_us']:.1f} µs, p99.9 {py['step_api']['p999_us']:.1f} µs")
        for text, ok in _verdicts(res):
            print(f"{'PASS' if ok else 'MISS'}  {text}")
    missed = [t for t, ok in _verdicts(res) if not ok]
    return 1 if args.check and missed else 0


if __name__ == "__main__":
    sys.exit(main())
