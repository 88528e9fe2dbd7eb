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

Issue 18 item 5 (``--base`` against the commit before it, 15–21 alternated runs each): the command
in 0.85–0.89 × the time and 0.85–0.93 × the CPU time of before, the fragment the same bit for
bit; time ratio 1.47–1.49 where the two vCPUs were shared so that pandas' read could not use both
(memory 2.24), 1.6–1.7 where it could (pandas' read 0.072 s, the command 0.12 s). What did it:
the plateau detector's temporaries no longer fault in fresh pages (``rptcal.allocator``: glibc's
malloc kept handing 576-kB blocks back to the OS; 2 800 page faults and a third of the detector's
time per drivetrain), no ``Plateau`` object per plateau when only the means are wanted, the
two-block running range as a difference, the standstill runs filtered before the loop, and the
SHA-256 at the lowest priority from the start of the read (it fills the read's idle core time
and waits for the single-threaded steps instead of taking a core from the read or the plateaus).
Tried and left out: scipy's running mean as a cumulative sum (bit-identical, slower), a
partition instead of the row sorts of the robust centres (slower), fewer passes or two threads
for the time check (under 1 ms), one OpenBLAS thread for the block sums (no change in-process).
What remains beyond the read: the plateaus (2 × 13 ms CPU), the time check (5–9 ms, one thread),
the SHA-256 (20–25 ms CPU) and the fragment (11–20 ms: h5py attributes and gzip, fsync).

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

Against a copy of the package (``--base DIR``: a directory holding an ``rptcal`` package, e.g.
``git archive HEAD rptcal | tar -x -C DIR``): the machine is noisy (identical code varies by
±30 % across minutes), so two worker processes, one importing ``rptcal`` from ``DIR`` and one
from this tree, take turns (one waits while the other runs), each timing its own
``pandas.read_parquet`` (after an untimed one) and ``fit_friction``, wall and CPU time (all
threads of the process); the medians of both, their ratios and the ratio of the two command
times (of the medians, and the median of the ratios of runs made one after the other) are
printed, and the two fragments are compared: equal bit for bit but for ``created`` and
``creator_version`` (a copy outside git has no revision). Exit status 1 if they differ.

Usage: ``python benchmarks/bench_fit_friction.py [--rows N] [--repeat K] [--source LOG] [--check]
[--base DIR]``; ``--check`` exits with status 1 when a target is missed.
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


_WORKER = r"""
import json, sys, time
import pandas as pd
from rptcal.console import set_quiet
from rptcal.commands.fit_friction import fit_friction
import rptcal
set_quiet(True)
log, out = sys.argv[1], sys.argv[2]
pd.read_parquet(log)
fit_friction([log], setup="hydraulic", output=out, force=True)   # warm-up
print(json.dumps({"package": rptcal.__file__}), flush=True)
for line in sys.stdin:
    what = line.strip()
    if what == "read":
        pd.read_parquet(log)  # untimed: settles the state the previous command left
        run = lambda: pd.read_parquet(log)  # noqa: E731
    elif what == "fit":
        run = lambda: fit_friction([log], setup="hydraulic", output=out, force=True)  # noqa: E731
    else:
        break
    c, t = time.process_time(), time.perf_counter()
    run()
    t, c = time.perf_counter() - t, time.process_time() - c
    print(json.dumps({"wall": t, "cpu": c}), flush=True)
"""


def _same_fragment(a: Path, b: Path) -> list[str]:
    """Where two fragments differ (``created`` and ``creator_version`` aside), bit for bit."""
    import numpy as np

    from rptcal.io.hdf5tree import read_tree

    ta, tb = read_tree(a), read_tree(b)
    skip = {"created", "creator_version"}
    diffs = [] if set(ta) == set(tb) else [f"groups {sorted(set(ta) ^ set(tb))}"]
    for g in sorted(set(ta) & set(tb)):
        na, nb = ta[g], tb[g]
        for k in sorted(set(na.attrs) | set(nb.attrs)):
            if k in skip:
                continue
            va, vb = na.attrs.get(k), nb.attrs.get(k)
            if type(va) is not type(vb) or np.asarray(va).tobytes() != np.asarray(vb).tobytes():
                diffs.append(f"{g} attribute {k}: {va!r} != {vb!r}")
        for k in sorted(set(na.datasets) | set(nb.datasets)):
            va, vb = na.datasets.get(k), nb.datasets.get(k)
            if va is None or vb is None:
                diffs.append(f"{g} dataset {k}: in one only")
                continue
            if g == "/provenance" and k in skip:
                continue
            va, vb = np.asarray(va), np.asarray(vb)
            same = va.dtype == vb.dtype and va.shape == vb.shape and (
                va.tolist() == vb.tolist() if va.dtype.kind == "O" else va.tobytes() == vb.tobytes())
            if not same:
                diffs.append(f"{g} dataset {k} differs")
    return diffs


def _compare(log: Path, base: Path, tmp: Path, repeat: int) -> int:
    """Time this tree's ``fit_friction`` against the package in ``base``, taking turns."""
    import os

    procs = {}
    for name, path in (("base", base.resolve()), ("new", ROOT)):
        env = {**os.environ, "PYTHONPATH": str(path)}
        (tmp / name).mkdir()
        procs[name] = subprocess.Popen(   # (in tmp: not this tree's rptcal from the cwd)
            [sys.executable, "-c", _WORKER, str(log), str(tmp / name / "friction.h5")],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, env=env, cwd=tmp)

    def ask(name: str, what: str) -> dict:
        proc = procs[name]
        proc.stdin.write(what + "\n")
        proc.stdin.flush()
        return json.loads(proc.stdout.readline())

    try:
        for name, proc in procs.items():
            line = proc.stdout.readline()
            if not line:
                sys.exit(f"error: the {name} worker failed (run it by hand to see why)")
            print(f"{name}: {json.loads(line)['package']}")
        got: dict[str, dict[str, list]] = {n: {"read": [], "fit": []} for n in procs}
        for k in range(repeat):
            for name in (("base", "new") if k % 2 == 0 else ("new", "base")):
                for what in ("read", "fit"):
                    got[name][what].append(ask(name, what))
    finally:
        for proc in procs.values():
            if proc.stdin and not proc.stdin.closed:
                proc.stdin.write("quit\n")
                proc.stdin.close()
            proc.wait()
    med = {n: {w: {m: statistics.median(r[m] for r in got[n][w]) for m in ("wall", "cpu")}
               for w in ("read", "fit")} for n in got}
    for n in ("base", "new"):
        m = med[n]
        print(f"{n:4s}: pd.read_parquet {m['read']['wall']:.3f} s (CPU {m['read']['cpu']:.3f} s), "
              f"fit_friction {m['fit']['wall']:.3f} s (CPU {m['fit']['cpu']:.3f} s), "
              f"ratio {m['fit']['wall'] / m['read']['wall']:.2f} (CPU "
              f"{m['fit']['cpu'] / m['read']['cpu']:.2f})")
        runs = ", ".join(f"{r['wall']:.3f}" for r in got[n]["fit"])
        print(f"      fit runs: {runs}")
    paired = {m: statistics.median(n[m] / b[m] for n, b in zip(got["new"]["fit"],
                                                                got["base"]["fit"], strict=True))
              for m in ("wall", "cpu")}
    print(f"new / base: wall {med['new']['fit']['wall'] / med['base']['fit']['wall']:.3f}, "
          f"CPU {med['new']['fit']['cpu'] / med['base']['fit']['cpu']:.3f} (medians); "
          f"wall {paired['wall']:.3f}, CPU {paired['cpu']:.3f} (median of the run-by-run ratios)")
    diffs = _same_fragment(tmp / "base" / "friction.h5", tmp / "new" / "friction.h5")
    print("fragments: the same (created, creator_version aside)" if not diffs else
          "fragments DIFFER: " + "; ".join(diffs[:5]))
    return 1 if diffs else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=3_600_000, help="rows of the log")
    parser.add_argument("--repeat", type=int, default=9, help="timed runs of each (>= 3)")
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    parser.add_argument("--source", type=Path, default=SOURCE, help="staircase log to tile")
    parser.add_argument("--base", type=Path, default=None,
                        help="directory with a copy of the rptcal package to compare against")
    args = parser.parse_args()
    repeat = max(3, args.repeat)
    if args.base is not None and not (args.base / "rptcal" / "__init__.py").is_file():
        sys.exit(f"error: --base {args.base}: no rptcal package in it (rptcal/__init__.py)")
    if args.base is not None:
        with tempfile.TemporaryDirectory(prefix="bench_fit_friction_") as tmp:
            log = Path(tmp) / "friction_1h.parquet"
            build_log(log, args.rows, args.source)
            return _compare(log, args.base, Path(tmp), repeat)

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
