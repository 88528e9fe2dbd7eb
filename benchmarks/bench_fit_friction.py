"""Benchmark: ``fit-friction`` on a one-hour 1 kHz log (3.6 M rows) against reading it with pandas.

Targets: the whole ``fit_friction`` command function (read, validate, find plateaus of both
drivetrains, fit, hash the input, write the fragment) in at most 1.5 × the time
``pandas.read_parquet`` needs for the same file (issue 18; issue 4 asked for 2 ×), and a peak memory
of at most 3 × the data's in-memory size (issue 4).

On the machine of issue 18 (2 shared vCPUs) the time ratio was 2.36 before it (median of 7, in the
same session) and 1.69–1.84 after (the log's checks and the reader no longer call BLAS from the
reading threads, whose OpenBLAS threads spun against each other; the standstill zero is found in
the drivetrains' workers); memory 2.1–2.3. The command's CPU time is some 1.7 × that of pandas' read
(which keeps both cores busy): the read itself, the plateaus of both drivetrains, the SHA-256
and the fragment, so on two cores its wall time stays near 1.6–1.7 × unless that work shrinks.
Single timings vary by ±15 %, so run it a few times.

The log is the committed synthetic hydraulic staircase (``datasets/friction_hydraulic.parquet``,
both drivetrains, with its encoder quantisation, noise, outliers and gap) tiled in time to
3.6 M rows and written to a temporary Parquet file with rptcal's own writer.

Timing: both are run in this process after one warm-up each, then the median of ``--repeat`` runs
(default 9) is taken, alternating the two. Each timed ``pandas.read_parquet`` follows an untimed
one: the first pandas read after the command is some 30 % slower (the allocator and cache state
the command leaves behind), which would flatter the ratio; the one after it is not. Memory: two
fresh subprocesses run the command once after importing everything: one reads the peak resident
set size of its own address space (``VmHWM`` of /proc/self/status, reset through
/proc/self/clear_refs just before the call) and subtracts the resident size just before the
call, the other the peak of ``tracemalloc`` (Python and numpy allocations only); the same is done
for ``rptcal.io.logs.read_log`` alone, to show how much of the time and memory is the reading of
the log. (``ru_maxrss`` is no measure here: Linux
carries the parent's peak over into a spawned child, so it reported this benchmark's own size.)
The data size is ``DataFrame.memory_usage(deep=True)`` of the file read by pandas.

Usage: ``python benchmarks/bench_fit_friction.py [--rows N] [--repeat K] [--source LOG] [--check]``;
``--check`` exits with status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "datasets" / "friction_hydraulic.parquet"
TIME_TARGET = 1.5
MEMORY_TARGET = 3.0

_CHILD = r"""
import json, os, sys, tracemalloc
from rptcal.console import set_quiet
from rptcal.commands.fit_friction import fit_friction
import rptcal.report.friction_plot, matplotlib.backends.backend_agg  # noqa: F401 (imports first)
set_quiet(True)
log, out, mode = sys.argv[1], sys.argv[2], sys.argv[3]
def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
def hwm():
    with open("/proc/self/status") as fh:
        line = next(x for x in fh if x.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024
from rptcal.io.logs import read_log
run = (lambda: read_log(log, keep_float32=True)) if mode.startswith("log") else \
    (lambda: fit_friction([log], setup="hydraulic", output=out, force=True))
if mode.endswith("rss"):
    before = rss()
    try:  # reset the peak to the current size (Linux >= 4.0)
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    run()
    print(json.dumps({"before": before, "peak": hwm()}))
else:
    tracemalloc.start()
    run()
    print(json.dumps({"peak": tracemalloc.get_traced_memory()[1]}))
"""


def build_log(path: Path, rows: int, source: Path = SOURCE) -> None:
    """Tile the synthetic staircase ``source`` to ``rows`` rows and write it to ``path``."""
    import numpy as np
    import pandas as pd

    from rptcal.io.tables import write_table

    if not source.exists():
        sys.exit(f"error: {source} not found (run `rptcal synth datasets --seed 0` first)")
    base = pd.read_parquet(source)
    period = float(base["t"].iloc[-1] - base["t"].iloc[0]) + float(np.median(np.diff(base["t"])))
    reps = -(-rows // len(base))
    parts = []
    for k in range(reps):
        part = base.copy()
        part["t"] = part["t"] + k * period
        parts.append(part)
    big = pd.concat(parts, ignore_index=True).iloc[:rows]
    write_table(big, path, force=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=3_600_000, help="rows of the log")
    parser.add_argument("--repeat", type=int, default=9, help="timed runs of each (>= 3)")
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    parser.add_argument("--source", type=Path, default=SOURCE, help="staircase log to tile")
    args = parser.parse_args()
    repeat = max(3, args.repeat)

    import pandas as pd

    from rptcal.commands.fit_friction import fit_friction
    from rptcal.console import set_quiet
    from rptcal.io.logs import read_log

    set_quiet(True)
    with tempfile.TemporaryDirectory(prefix="bench_fit_friction_") as tmp:
        log = Path(tmp) / "friction_1h.parquet"
        out = Path(tmp) / "friction.h5"
        build_log(log, args.rows, args.source)
        frame = pd.read_parquet(log)
        data_bytes = int(frame.memory_usage(deep=True).sum())
        n_rows, n_cols = frame.shape
        del frame

        pd.read_parquet(log)  # warm-up (file cache, imports)
        fit_friction([log], setup="hydraulic", output=out, force=True)
        t_read, t_fit, t_log = [], [], []
        for _ in range(repeat):
            pd.read_parquet(log)  # untimed: settles the state the previous command left
            t = time.perf_counter()
            pd.read_parquet(log)
            t_read.append(time.perf_counter() - t)
            t = time.perf_counter()
            summary = fit_friction([log], setup="hydraulic", output=out, force=True)
            t_fit.append(time.perf_counter() - t)
            t = time.perf_counter()
            read_log(log, keep_float32=True)  # as fit_friction reads it
            t_log.append(time.perf_counter() - t)
        read_s, fit_s = statistics.median(t_read), statistics.median(t_fit)
        log_s = statistics.median(t_log)

        mem = {}
        for mode in ("rss", "tracemalloc", "log_rss", "log_tracemalloc"):
            proc = subprocess.run([sys.executable, "-c", _CHILD, str(log), str(out), mode],
                                  capture_output=True, text=True, check=True)
            mem[mode] = json.loads(proc.stdout.strip().splitlines()[-1])
    rss_peak = mem["rss"]["peak"] - mem["rss"]["before"]
    trace_peak = mem["tracemalloc"]["peak"]

    log_peak = max(mem["log_rss"]["peak"] - mem["log_rss"]["before"],
                   mem["log_tracemalloc"]["peak"])
    time_ratio = fit_s / read_s
    mem_ratio = max(rss_peak, trace_peak) / data_bytes
    mb = 1e-6
    print(f"log: {n_rows} rows x {n_cols} columns, {data_bytes * mb:.1f} MB in memory "
          f"(pandas), {repeat} timed runs each")
    for r, e in summary.items():
        print(f"  {r}: {e['n_plateaus']} plateaus, alpha {e['alpha']:.6g} N·m·s, "
              f"beta {e['beta']:.6g} N·m")
    print(f"pd.read_parquet:     median {read_s:.3f} s  (runs: "
          f"{', '.join(f'{x:.3f}' for x in t_read)})")
    print(f"fit_friction:        median {fit_s:.3f} s  (runs: "
          f"{', '.join(f'{x:.3f}' for x in t_fit)})")
    print(f"  of which read_log: median {log_s:.3f} s  ({log_s / read_s:.2f} x read_parquet; "
          "rptcal.io reading and validating the log)")
    print(f"time ratio:          {time_ratio:.2f}  (target <= {TIME_TARGET:g})")
    print(f"peak memory:         {rss_peak * mb:.1f} MB above the start RSS, "
          f"{trace_peak * mb:.1f} MB tracemalloc peak")
    print(f"memory ratio:        {mem_ratio:.2f}  (larger of the two / data size; "
          f"target <= {MEMORY_TARGET:g})")
    print(f"  read_log alone:    {log_peak * mb:.1f} MB peak ({log_peak / data_bytes:.2f} x data)")
    ok = time_ratio <= TIME_TARGET and mem_ratio <= MEMORY_TARGET
    print("targets met" if ok else "target NOT met")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
