"""Benchmark: the whole ``rptcal emulate`` process of a 60 s scenario, start-up included (issue 18).

Target: the process — interpreter start, imports, bundle and plant loading, the closed loop of
60 000 steps, the run file and the summary — in at most 1 s with a warm kernel cache, i.e. at
least 60× real time including the start-up (baseline before issue 18: ≈ 3.0 s, 20× real time).
And the first run after a fresh install without ``rptcal warmup`` (``--cold``, an empty kernel
cache through ``NUMBA_CACHE_DIR``): at most 20 s, saying why it takes long.

The scenario is ``datasets/scenarios/pump.toml`` with its duration set to 60 s (written to a
temporary folder), against the newest ``bundles/synthetic-cr-rpt-v*.h5`` (four-quadrant tables;
``make demo`` writes it) and ``datasets/plant.toml``, as the command line runs it::

    rptcal emulate BUNDLE --scenario pump60.toml -o run.parquet --plant datasets/plant.toml

Timing: one untimed run first (it fills the kernel cache if needed), then ``--repeat`` runs of
the process (default 7), their wall time (median) and CPU time (user + system of the child;
the machine's other load inflates the wall time more than this). The breakdown comes from
``--repeat`` more runs of the same command in a driver that times the stages of
``rptcal.commands.emulate.emulate`` (imports, scenario, bundle, plant, the simulation's set-up
and its loop, the run file, the summary; ``interpreter`` is the process's wall time outside
the driver: Python's own start and exit) and says how the kernels ran (``aot``: the
ahead-of-time module of ``rptcal warmup``, numba not imported; ``jit``: numba's cache).
With ``--base DIR`` the same runs are made with the package in ``DIR`` (a copy of an older
``rptcal``, e.g. ``cp -r rptcal /tmp/base/``; run with ``PYTHONPATH=DIR``), alternating, for a
ratio measured in one run.

Usage: ``python benchmarks/bench_startup.py [--repeat K] [--base DIR] [--cold] [--bundle B]
[--check]``; ``--check`` exits with status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "datasets" / "scenarios" / "pump.toml"
PLANT = ROOT / "datasets" / "plant.toml"
DURATION = 60.0          # simulated [s]
TARGET_S = 1.0           # whole process, warm cache [s]
COLD_TARGET_S = 20.0     # the first run after a fresh install [s]
BASELINE_S = 3.0         # whole process before issue 18 (issue 18, the brief) [s]

_DRIVER = r"""
import json, sys, time
T0 = time.perf_counter()
marks = {}
def timed(owner, name, label):
    fn = getattr(owner, name)
    raw = fn.__func__ if isinstance(fn, classmethod) else fn
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return raw(*a, **k)
        finally:
            marks[label] = marks.get(label, 0.0) + time.perf_counter() - t
    setattr(owner, name, classmethod(wrapper) if isinstance(fn, classmethod) else wrapper)
t = time.perf_counter()
import rptcal.cli
import rptcal.commands.emulate
import rptcal.bundle, rptcal.runtime.scenario, rptcal.runtime.plant_file, rptcal.runtime.run
import rptcal.runtime.emulator
sim = sys.modules["rptcal.runtime.simulate"]
marks["imports"] = time.perf_counter() - t
timed(rptcal.runtime.scenario, "load_scenario", "scenario")
timed(rptcal.bundle, "load", "bundle")
timed(rptcal.runtime.plant_file, "load_plant", "plant")
# the simulation's stages, called by emulate directly or through sim.simulate (which looks
# them up in its module): set-up and finish, and the loop (its kernel time; the rest of
# run_loop counts as set-up)
timed(sim, "prepare_loop", "simulate")
timed(sim, "finish_loop", "simulate")
timed(rptcal.runtime.run.Run, "fidelity", "fidelity")
timed(rptcal.runtime.run.Run, "save", "save")
timed(rptcal.runtime.run.Run, "summary", "summary")
loop = []
original = sim.run_loop
def run_loop(*a, **k):
    t = time.perf_counter()
    wall = original(*a, **k)
    marks["simulate"] = marks.get("simulate", 0.0) + time.perf_counter() - t - wall
    loop.append(wall)
    return wall
sim.run_loop = run_loop
sys.argv = ["rptcal", "-q", "emulate", *sys.argv[1:]]
try:
    rptcal.cli.main()
except SystemExit as exc:
    if exc.code:
        raise
marks["loop"] = loop[0] if loop else float("nan")
marks["driver"] = time.perf_counter() - T0
kernels = "aot" if "numba" not in sys.modules else "jit"
print(json.dumps({"marks": marks, "kernels": kernels}))
"""


def newest_bundle() -> Path:
    """The newest ``bundles/synthetic-cr-rpt-v*.h5`` (highest version)."""
    found = sorted(ROOT.glob("bundles/synthetic-cr-rpt-v*.h5"),
                   key=lambda p: int(re.search(r"-v(\d+)\.h5$", p.name).group(1)))
    if not found:
        sys.exit("error: no bundles/synthetic-cr-rpt-v*.h5 (run `make demo` first)")
    return found[-1]


def write_scenario(folder: Path) -> Path:
    """``pump.toml`` with a 60 s duration."""
    text = SCENARIO.read_text()
    text, n = re.subn(r"(?m)^duration\s*=\s*[0-9.eE+-]+", f"duration = {DURATION}", text)
    if n != 1:
        sys.exit(f"error: {SCENARIO}: no 'duration = …' line to change")
    path = folder / "pump60.toml"
    path.write_text(text)
    return path


_PYCACHE: dict[str, str] = {}


def _env(package: Path | None, extra: dict | None = None) -> dict:
    """The children's environment: ``PYTHONPATH=package`` for an older copy, else as given.

    Python caches the compiled bytecode of the modules it imports (pip does it for the installed
    packages, Python for rptcal on its first run), unless ``PYTHONDONTWRITEBYTECODE`` is set, as
    some sandboxes do: then every run compiles every rptcal module again (some 0.15 s). Unless
    ``--as-is``, the children cache it under the benchmark's temporary folder
    (``PYTHONPYCACHEPREFIX``), as an installation would.
    """
    env = dict(os.environ)
    env.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})
    if package is not None:
        env["PYTHONPATH"] = str(package)
    if _PYCACHE:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = _PYCACHE["prefix"]
    env.update(extra or {})
    return env


def run_process(args: list[str], env: dict, cwd: Path) -> tuple[float, float, str, str]:
    """Wall and CPU time [s] of one child process, its stdout and stderr."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                         cwd=cwd)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        sys.exit(f"error: {' '.join(args[:3])} … failed:\n{res.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, res.stdout, res.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed runs (>= 3)")
    parser.add_argument("--base", type=Path, default=None,
                        help="folder holding an older rptcal package, for the ratio")
    parser.add_argument("--bundle", type=Path, default=None, help="bundle (default: newest)")
    parser.add_argument("--cold", action="store_true",
                        help="also time the first run with an empty kernel cache (≈ 20 s)")
    parser.add_argument("--as-is", action="store_true",
                        help="keep PYTHONDONTWRITEBYTECODE if the environment sets it")
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = parser.parse_args()
    repeat = max(3, args.repeat)
    bundle = (args.bundle or newest_bundle()).resolve()
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        tmp = Path(tmp)
        bytecode = "cached"
        if os.environ.get("PYTHONDONTWRITEBYTECODE"):
            if args.as_is:
                bytecode = "not cached (PYTHONDONTWRITEBYTECODE, --as-is)"
            else:
                _PYCACHE["prefix"] = str(tmp / "pycache")
                bytecode = ("cached in the temporary folder (the environment sets "
                            "PYTHONDONTWRITEBYTECODE)")
        scenario = write_scenario(tmp)
        out = tmp / "run.parquet"
        command = [str(bundle), "--scenario", str(scenario), "-o", str(out), "--plant",
                   str(PLANT), "--force"]
        variants = {"now": None} if args.base is None else {"now": None, "base": args.base}
        # the children run in the temporary folder, so that PYTHONPATH (or the installed
        # package) decides which rptcal they import, not the current folder
        for package in variants.values():
            run_process(["-m", "rptcal", "-q", "emulate", *command], _env(package), tmp)
        walls = {k: [] for k in variants}
        cpus = {k: [] for k in variants}
        for _ in range(repeat):
            for name, package in variants.items():
                wall, cpu, _, _ = run_process(["-m", "rptcal", "-q", "emulate", *command],
                                              _env(package), tmp)
                walls[name].append(wall)
                cpus[name].append(cpu)
        parts: dict[str, list[float]] = {}
        kernels = set()
        for _ in range(repeat):
            wall, _, stdout, _ = run_process(["-c", _DRIVER, *command], _env(None), tmp)
            found = json.loads(stdout.strip().splitlines()[-1])
            kernels.add(found["kernels"])
            marks = found["marks"]
            marks["interpreter"] = wall - marks.pop("driver")
            for k, v in marks.items():
                parts.setdefault(k, []).append(v)
        cold = None
        if args.cold:
            cache = tmp / "cold-cache"
            cache.mkdir()
            wall, cpu, _, stderr = run_process(
                ["-m", "rptcal", "emulate", *command], _env(None, {"NUMBA_CACHE_DIR": str(cache)}),
                tmp)
            said = next((line for line in stderr.splitlines() if "compiling" in line), None)
            cold = (wall, cpu, said)

    now = statistics.median(walls["now"])
    print(f"rptcal emulate of a {DURATION:g} s scenario (pump.toml), bundle {bundle.name}, "
          f"{repeat} runs each; bytecode {bytecode}")
    print(f"whole process:       median {now:.3f} s wall (runs: "
          f"{', '.join(f'{x:.2f}' for x in walls['now'])}), {statistics.median(cpus['now']):.3f} "
          "s CPU")
    print(f"real-time factor:    {DURATION / now:.1f}× including start-up "
          f"(target >= {DURATION / TARGET_S:g}×)")
    print(f"vs baseline:         {now / BASELINE_S:.2f} of the {BASELINE_S:g} s before issue 18 "
          f"({BASELINE_S / now:.2f}× faster; target <= {TARGET_S:g} s)")
    if "base" in walls:
        base = statistics.median(walls["base"])
        print(f"--base {args.base}:  median {base:.3f} s wall, "
              f"{statistics.median(cpus['base']):.3f} s CPU → ratio now/base {now / base:.2f} "
              f"(measured in this run)")
    print(f"breakdown (median of {repeat} driver runs; kernels: {', '.join(sorted(kernels))}):")
    order = ["interpreter", "imports", "scenario", "bundle", "plant", "simulate", "loop",
             "fidelity", "save", "summary"]
    labels = {"interpreter": "Python start and exit", "imports": "imports (CLI, runtime)",
              "scenario": "scenario file", "bundle": "bundle load and checks",
              "plant": "plant file", "simulate": "simulation set-up (packing, start)",
              "loop": "closed loop (60 000 steps)", "fidelity": "fidelity measures",
              "save": "run file (Parquet)", "summary": "summary (steady, tracking, inertia)"}
    total = 0.0
    for key in order + [k for k in parts if k not in order]:
        if key in parts:
            v = statistics.median(parts[key])
            total += v
            print(f"  {labels.get(key, key):38s} {v:.3f} s")
    print(f"  {'(sum; the rest is the CLI and output)':38s} {total:.3f} s")
    ok = now <= TARGET_S
    if cold is not None:
        wall, cpu, said = cold
        print(f"first run, empty kernel cache: {wall:.1f} s wall, {cpu:.1f} s CPU "
              f"(target <= {COLD_TARGET_S:g} s); it said: {said or '(nothing)'}")
        ok = ok and wall <= COLD_TARGET_S and said is not None
    print("targets met" if ok else "target NOT met")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
