"""Benchmark: ``rptcal synth`` (the whole synthetic dataset, seed 0) against the 30 s target.

Target (issue #18): the whole command — start of the process, imports, the simulation of every
test, the measurement, the CFD set and the writing of all 16 files — in at most 30 s on the
project's 2-core machine. The numpy simulation it replaced took about 100 s there.

Each run is a fresh ``python -m rptcal synth OUT --seed 0 --force`` process (what a user runs),
timed from outside (wall time, and the CPU time of all its threads, which a busy machine
disturbs less); the figure is the median of ``--repeat`` runs (default 3). One untimed run
first compiles the simulation kernels if their cache is cold (``rptcal.integrator.kernel``; the
first run after an install or a change of any kernel source pays some 10 s of compilation) and
is reported apart. ``--check`` also compares every file with the shipped ``datasets/`` (seed 0
must give the same bytes) and exits with status 1 when a file differs or the target is missed.

``--tree DIR`` times the rptcal of another checkout (the figure before a change).

Usage: ``python benchmarks/bench_synth.py [--repeat K] [--tree DIR] [--check]``.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"
TARGET = 30.0


def _synth(out: Path, tree: Path) -> tuple[float, float]:
    """Wall time and CPU time (user + system, all threads) of one ``rptcal synth`` process [s]."""
    cmd = [sys.executable, "-m", "rptcal", "synth", str(out), "--seed", "0", "--force"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        sys.exit(f"error: rptcal synth failed:\n{res.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs (median) [3]")
    parser.add_argument("--tree", type=Path, default=ROOT,
                        help="the checkout whose rptcal runs (e.g. an older one, for the figure "
                             "before a change) [this one]")
    parser.add_argument("--check", action="store_true",
                        help="compare with datasets/ and exit 1 on a difference or a miss")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-synth-") as tmp:
        out = Path(tmp) / "ds"
        first, _ = _synth(out, args.tree)
        print(f"first run (compiles the kernels if their cache is cold): {first:.1f} s")
        times, cpus = [], []
        for i in range(args.repeat):
            wall, cpu = _synth(out, args.tree)
            times.append(wall)
            cpus.append(cpu)
            print(f"run {i + 1}: {wall:.1f} s (CPU {cpu:.1f} s)")
        median = statistics.median(times)
        print(f"rptcal synth (seed 0, {args.tree}, {os.cpu_count()} cores): median {median:.1f} s "
              f"of {args.repeat} (CPU {statistics.median(cpus):.1f} s); target {TARGET:.0f} s, "
              f"ratio {median / TARGET:.2f}")
        ok = median <= TARGET
        if args.check:
            names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
            differ = [n for n in names if (DATASETS / n).exists()
                      and not filecmp.cmp(out / n, DATASETS / n, shallow=False)]
            print(f"files identical to datasets/: {len(names) - len(differ)} of {len(names)}"
                  + (f"; differ: {', '.join(differ)}" if differ else ""))
            ok = ok and not differ
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
