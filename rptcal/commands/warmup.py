"""``rptcal warmup``: compile every kernel into the kernel cache before the first run needs it.

The kernels (:func:`rptcal.integrator.kernel`) are otherwise compiled on their first call, which
makes the first ``rptcal emulate`` after an install or an update take some 20 s. ``warmup``
compiles (or finds in the cache) each kernel that Python code calls, with the argument types it
is called with (:data:`ENTRY_POINTS`; the kernels they call are compiled with them), then builds
the ahead-of-time module of the runtime's entry points (:func:`rptcal.kernel_cache.build_aot`),
with which a run does not import numba at all. ``make test`` and ``make demo`` run it once after
installing. A second call finds everything cached and takes a second or so.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import import_module

from rptcal.console import info, warn

__all__ = ["ENTRY_POINTS", "EMULATE_ENTRIES", "EntryPoint", "warmup", "compile_entries"]


@dataclass(frozen=True)
class EntryPoint:
    """A kernel that Python code calls, and the argument types it is called with.

    Attributes
    ----------
    module, name : str
        Where the kernel is (``rptcal.runtime.simulate``, ``closed_loop``).
    args : str
        One letter per argument: ``A`` a float buffer (1-D contiguous float64), ``f`` a float,
        ``i`` an int, ``I`` a 1-D int64 array, ``C``/``F`` a 2-D float64 array in C/Fortran
        order, ``c``/``p`` a 2-D bool array in C/Fortran order.
    aot : bool
        Exported by the ahead-of-time module (the runtime's entry points; the synthetic rig's
        loop runs in several threads at once, which only the just-in-time form allows: it
        releases the GIL).
    """

    module: str
    name: str
    args: str
    aot: bool = True

    @property
    def label(self) -> str:
        return f"{self.module.removeprefix('rptcal.')}.{self.name}"


#: Every kernel called from Python code, with the types of its arguments at those calls.
ENTRY_POINTS = (
    EntryPoint("rptcal.runtime.conduit", "quasi_static_flow", "Afff"),
    EntryPoint("rptcal.runtime.conduit", "head_loss", "Af"),
    EntryPoint("rptcal.runtime.conduit", "flow_balance", "Afff"),
    EntryPoint("rptcal.runtime.rpt", "operating_point", "Afff"),
    EntryPoint("rptcal.runtime.rpt", "_flow_limits", "Aff"),
    EntryPoint("rptcal.runtime.rpt", "has_four_quadrant", "A"),
    EntryPoint("rptcal.runtime.step", "_start_speed", "Aif"),
    EntryPoint("rptcal.runtime.step", "steady_load", "AAff"),
    EntryPoint("rptcal.runtime.step", "emulator_step", "AAff"),
    EntryPoint("rptcal.runtime.step", "emulator_step_measured", "AAffffffi"),
    EntryPoint("rptcal.runtime.simulate", "closed_loop_init", "AAff"),
    EntryPoint("rptcal.runtime.simulate", "closed_loop", "AAAAAiiiiA"),
    EntryPoint("rptcal.runtime.batch", "batch_step", "AIAIAAAAAAiA"),
    EntryPoint("rptcal.runtime.batch", "closed_loop_batch", "AIAIAAAIiiIIAI"),
    EntryPoint("rptcal.synth.simulation", "advance_runs", "iififICCCFpFFpFFFFFF", aot=False),
    EntryPoint("rptcal.synth.simulation", "advance_runs", "iififICCCCcCCcCCCCCC", aot=False),
)


#: The entry points ``rptcal emulate`` calls (compiled together on a cold cache).
EMULATE_ENTRIES = ("runtime.conduit.quasi_static_flow", "runtime.step._start_speed",
                   "runtime.rpt.has_four_quadrant", "runtime.step.steady_load",
                   "runtime.simulate.closed_loop_init", "runtime.simulate.closed_loop")
#: What a helper process compiles when there are two cores: the closed loop (its call tree
#: besides the emulator step's: the plant and the reference model) and the synthetic rig's loop.
#: numba compiles one function at a time per process, so this is where a second core helps.
_HELPER = ("runtime.simulate.closed_loop", "synth.simulation.advance_runs")


def _argtypes(spec: str) -> tuple:
    from numba import types as t

    codes = {"A": t.float64[::1], "f": t.float64, "i": t.int64, "I": t.int64[::1],
             "C": t.float64[:, ::1], "F": t.float64[::1, :], "c": t.boolean[:, ::1],
             "p": t.boolean[::1, :]}
    return tuple(codes[c] for c in spec)


def _kernel(entry: EntryPoint):
    from rptcal.integrator import Kernel

    k = getattr(import_module(entry.module), entry.name, None)
    if not isinstance(k, Kernel):
        raise RuntimeError(f"{entry.label} is not a kernel")
    return k


def _compile_one(entry: EntryPoint) -> dict:
    """JIT-compile (or load) one entry point here: ``name``, ``status``, ``seconds``."""
    d = _kernel(entry).dispatcher
    args = _argtypes(entry.args)
    hits = sum(d._cache_hits.values())
    known = args in d.overloads
    t = time.perf_counter()
    d.compile(args)
    status = "cached" if known or sum(d._cache_hits.values()) > hits else "compiled"
    return {"name": entry.label, "status": status, "seconds": time.perf_counter() - t}


def _helper_main(indices: list[str]) -> None:
    """In the helper process: compile the entries (by their index in :data:`ENTRY_POINTS`),
    print their reports as JSON."""
    print(json.dumps([_compile_one(ENTRY_POINTS[int(i)]) for i in indices]))


def compile_entries(labels=None, *, jobs: int = 1, say=None) -> list[dict]:
    """JIT-compile (or load) entry points into the kernel cache, on up to two processes.

    With ``jobs`` ≥ 2 the entries of :data:`_HELPER` among them are compiled by a helper process
    (``python -c``, same environment, so the same cache folder) while this one compiles the
    others; then this process loads the helper's from the cache. A helper that fails leaves its
    entries to this process.

    Parameters
    ----------
    labels : iterable of str, optional
        Entry points by :attr:`EntryPoint.label` (default: all of :data:`ENTRY_POINTS`).
    jobs : int
        Processes to use (1 or 2).
    say : callable, optional
        ``say(report, n, total)`` after each entry (for progress lines).

    Returns
    -------
    list of dict
        Per entry, in the order of :data:`ENTRY_POINTS`: ``name``, ``status``
        (``cached``/``compiled``), ``seconds``, and ``helper`` (compiled by the helper).
    """
    from rptcal.kernel_cache import kernel_cache_dir

    if kernel_cache_dir() is None:
        jobs = 1            # no cache folder: what a helper compiles would not reach this process
    chosen = None if labels is None else set(labels)
    wanted = [i for i, e in enumerate(ENTRY_POINTS) if chosen is None or e.label in chosen]
    helped = [i for i in wanted if ENTRY_POINTS[i].label in _HELPER] if jobs > 1 else []
    child = None
    if helped:
        child = subprocess.Popen(
            [sys.executable, "-c", "import sys; from rptcal.commands.warmup import "
             "_helper_main; _helper_main(sys.argv[1:])", *map(str, helped)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    reports: dict[int, dict] = {}
    try:
        for i in wanted:
            if i not in helped:
                reports[i] = _compile_one(ENTRY_POINTS[i])
                if say is not None:
                    say(reports[i], len(reports), len(wanted))
        done: dict[int, dict] = {}
        if child is not None:
            out, err = child.communicate()
            if child.returncode == 0:
                done = dict(zip(helped, json.loads(out.strip().splitlines()[-1]), strict=True))
            else:
                last = (err.strip().splitlines() or ["no message"])[-1]
                warn(f"warmup: the helper process failed ({last}); compiling here")
        for i in helped:
            mine = _compile_one(ENTRY_POINTS[i])    # loaded from the cache the helper filled
            reports[i] = {**done[i], "helper": True} if i in done else mine
            if say is not None:
                say(reports[i], len(reports), len(wanted))
    finally:
        if child is not None and child.poll() is None:      # interrupted: end the helper
            child.kill()
            child.wait()
    return [reports[i] for i in wanted]


def warmup(*, aot: bool = True, progress: bool = True, jobs: int | None = None) -> dict:
    """Compile (or load) every kernel into the kernel cache, then the ahead-of-time module.

    Parameters
    ----------
    aot : bool
        Also build the ahead-of-time module of the runtime's entry points (needs a C compiler;
        without one a warning says so and the runs load their kernels from the just-in-time
        cache).
    progress : bool
        Say on stderr what is compiled and how long it took.
    jobs : int, optional
        Processes compiling at once, 1 or 2 (default: 2 where two cores are usable).

    Returns
    -------
    dict
        ``backend`` (``numba`` or ``python``), ``cache`` (the folder), ``kernels`` (per entry
        point ``name``, ``status`` ``cached``/``compiled`` and ``seconds``), ``aot`` (``path``,
        ``status`` ``cached``/``built``/``failed``/``off``, ``seconds`` and, when it failed,
        ``error``) and ``seconds`` (the whole warm-up) [s].
    """
    from rptcal.integrator import jit_enabled
    from rptcal.kernel_cache import aot_function, aot_path, build_aot, kernel_cache_dir

    say = info if progress else (lambda _msg: None)
    start = time.perf_counter()
    if not jit_enabled():
        say("warmup: kernels run interpreted (RPTCAL_JIT=0 or numba not installed): nothing to "
            "compile")
        return {"backend": "python", "cache": None, "kernels": [],
                "aot": {"path": None, "status": "off", "seconds": 0.0}, "seconds": 0.0}
    folder = kernel_cache_dir()
    say(f"warmup: kernel cache {folder or '(none writable: kernels compile in memory)'}")
    if jobs is None:
        from rptcal.cores import usable_cores

        jobs = min(2, usable_cores())

    def line(r: dict, n: int, total: int) -> None:
        where = " in a helper process" if r.get("helper") else ""
        say(f"warmup: [{n}/{total}] {r['name']} {r['status']}{where} ({r['seconds']:.1f} s)")

    kernels = compile_entries(jobs=jobs, say=line)
    exported = []
    for entry in ENTRY_POINTS:
        if entry.aot:
            k = _kernel(entry)
            exported.append((k, k.dispatcher.overloads[_argtypes(entry.args)].signature))
    report = {"path": None, "status": "off", "seconds": 0.0}
    if aot:
        path = aot_path()
        report["path"] = None if path is None else str(path)
        if path is not None and all(aot_function(k.aot_name) is not None for k, _ in exported):
            report["status"] = "cached"
            say(f"warmup: ahead-of-time module cached ({path.name})")
        else:
            say(f"warmup: building the ahead-of-time module of {len(exported)} entry points …")
            t = time.perf_counter()
            try:
                built = build_aot(exported)
            except RuntimeError as exc:
                report.update(status="failed", error=str(exc),
                              seconds=time.perf_counter() - t)
                warn(f"warmup: ahead-of-time module not built ({exc}); runs load the kernels "
                     "from the just-in-time cache (about 0.5 s more per run)")
            else:
                report.update(path=str(built), status="built", seconds=time.perf_counter() - t)
                say(f"warmup: ahead-of-time module built in {report['seconds']:.1f} s "
                    f"({built.name})")
    total = time.perf_counter() - start
    fresh = sum(k["status"] == "compiled" for k in kernels)
    say(f"warmup: {len(kernels)} kernels ({fresh} compiled, {len(kernels) - fresh} cached) "
        f"in {total:.1f} s")
    return {"backend": "numba", "cache": folder, "kernels": kernels, "aot": report,
            "seconds": total}
