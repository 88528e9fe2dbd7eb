"""``rptcal warmup``, the kernel cache and the ahead-of-time kernels (issue 18, item 2).

The warm-up must compile (or find) every kernel that Python code calls with the argument types
of those calls (:data:`rptcal.commands.warmup.ENTRY_POINTS`): checked by running the emulator's
closed loop and step API in a fresh process and asking numba whether it compiled anything. The
ahead-of-time module must give the just-in-time kernels' bits, and a run with it must not
import numba. Tests that need numba skip without it; those that need the ahead-of-time module
skip when it could not be built here (no C compiler).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rptcal.integrator import kernel_backend

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
compiled = pytest.mark.skipif(kernel_backend() != "numba", reason="kernels run interpreted")


def _run(args: list[str], *, env: dict | None = None, cwd: Path | None = None,
         timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, cwd=cwd, timeout=timeout)


def _warmup_json(*extra: str) -> tuple[dict, str]:
    res = _run(["-m", "rptcal", "warmup", "--json", *extra])
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), res.stderr


@pytest.fixture(scope="module")
def warmed() -> tuple[dict, str, dict, str]:
    """Two ``rptcal warmup --json`` calls in a row (the first may compile everything)."""
    if kernel_backend() != "numba":
        pytest.skip("kernels run interpreted")
    first = _warmup_json()
    second = _warmup_json()
    return (*first, *second)


@compiled
def test_warmup_reports_every_kernel_then_finds_them_cached(warmed):
    from rptcal.commands.warmup import ENTRY_POINTS

    first, first_err, second, second_err = warmed
    labels = [e.label for e in ENTRY_POINTS]
    assert [k["name"] for k in first["kernels"]] == labels
    assert {k["status"] for k in first["kernels"]} <= {"compiled", "cached"}
    assert first["backend"] == "numba" and Path(first["cache"]).is_dir()
    for e in ENTRY_POINTS:       # one progress line per kernel, with its time
        assert f"{e.label} " in first_err
    assert f"warmup: {len(labels)} kernels (" in first_err
    # the second call compiles nothing and says so
    assert [k["status"] for k in second["kernels"]] == ["cached"] * len(labels)
    assert "(0 compiled" in second_err
    if first["aot"]["status"] in ("built", "cached"):
        assert second["aot"]["status"] == "cached"
        assert "ahead-of-time module cached" in second_err
    else:   # no C compiler here: a warning says so, and runs use the JIT cache
        assert first["aot"]["status"] == "failed" and "warning:" in first_err


_DRIVER = r"""
import json, sys, hashlib
sys.path.insert(0, {tests!r})
import numpy as np
from pathlib import Path
from rptcal.bundle import load
from rptcal.runtime.emulator import Emulator, EmulatorParams
from rptcal.runtime.conduit import HydraulicSystem
from rptcal.runtime.plant_file import load_plant
from rptcal.runtime.scenario import load_scenario
import rptcal.runtime.simulate
simulate = sys.modules["rptcal.runtime.simulate"].simulate
from rptcal.integrator import Kernel
bundle, scenario, plant, record = sys.argv[1:5]
calls = set()
if record == "1":           # every call from Python code: (module, name, argument types)
    import numba

    def recorder(cls):
        def call(self, *args):
            calls.add((cls.py_func.__module__, cls.py_func.__name__,
                       tuple(str(numba.typeof(a)) for a in args)))
            return cls._numba_dispatcher(*args)
        return call
    for mod in list(sys.modules.values()):
        for obj in list(getattr(mod, "__dict__", {{}}).values()):
            if isinstance(obj, Kernel) and "_impl" not in type(obj).__dict__:
                type(obj)._numba_dispatcher = obj.dispatcher
                type(obj).__call__ = recorder(type(obj))
sc = load_scenario(scenario)
b = load(bundle)
params = EmulatorParams.from_bundle(b, sc.mode, sc.fallhead)
run = simulate(sc, params, load_plant(plant), progress=False)
digest = hashlib.sha256()
for name in sorted(run.data):
    digest.update(name.encode() + np.ascontiguousarray(run.data[name]).tobytes())
# the step API, with and without the measured inputs, and the hydraulic system's methods
emu = Emulator.from_bundle(bundle, mode=sc.mode, fallhead=sc.fallhead)
steps = []
for k in range(50):
    steps.append(emu.step(120.0, 114.0)[:2])
    steps.append(emu.step(120.0, 114.0, tau_shaft1=-100.0, tau_shaft2=-80.0, theta1=0.01 * k,
                          theta2=0.01 * k)[:2])
digest.update(np.asarray(steps).tobytes())
hyd = HydraulicSystem(params.rig, sc.mode, sc.fallhead, params.tables)
q = hyd.steady_flow(120.0, 114.0)
values = [q, hyd.head_loss(q), hyd.balance(q, 120.0, 114.0), *hyd.flow_limits(120.0, 114.0),
          *hyd.operating_point(q, 120.0, 114.0).values()]
digest.update(np.asarray(values, dtype=float).tobytes())
compiled = []
for mod in list(sys.modules.values()):
    for obj in list(getattr(mod, "__dict__", {{}}).values()):
        if isinstance(obj, Kernel):
            d = type(obj).__dict__.get("_numba_dispatcher")
            if d is not None and sum(d._cache_misses.values()):
                compiled.append(obj.py_func.__qualname__)
print(json.dumps({{"digest": digest.hexdigest(), "numba": "numba" in sys.modules,
                  "compiled": sorted(set(compiled)), "calls": sorted(calls)}}))
"""


@pytest.fixture(scope="module")
def bundle_case(tmp_path_factory, truth, warmed):
    """A bundle of the truth, a 1.5 s scenario and the synthetic rig's plant file."""
    from test_runtime_helpers import scenario_text, truth_bundle

    tmp = tmp_path_factory.mktemp("warm")
    bundle = truth_bundle(tmp / "b", truth)
    scenario = tmp / "pump.toml"
    scenario.write_text(scenario_text("pump", duration=1.5, release_at=1.2, ppr=1024))
    return bundle, scenario, ROOT / "datasets" / "plant.toml", tmp


def _drive(case, record: bool = False, **env) -> dict:
    bundle, scenario, plant, tmp = case
    res = _run(["-c", _DRIVER.format(tests=str(TESTS)), str(bundle), str(scenario), str(plant),
                "1" if record else "0"], env=env, cwd=tmp)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


@compiled
def test_every_kernel_call_from_python_is_an_entry_point(bundle_case):
    """The closed loop, the step API and HydraulicSystem call kernels only with the argument
    types ENTRY_POINTS lists (so warmup compiles them and the AOT module exports them), and
    after warmup they compile nothing."""
    from rptcal.commands.warmup import ENTRY_POINTS, _argtypes

    jit = _drive(bundle_case, record=True, RPTCAL_AOT="0")
    assert jit["numba"] and jit["compiled"] == []
    listed = {(e.module, e.name, tuple(str(t) for t in _argtypes(e.args))) for e in ENTRY_POINTS
              if e.aot}
    calls = {tuple(c[:2]) + (tuple(c[2]),) for c in jit["calls"]}
    assert calls, "no kernel calls recorded"
    assert calls <= listed, sorted(calls - listed)


@compiled
def test_ahead_of_time_kernels_give_the_jit_bits_without_numba(bundle_case, warmed):
    if warmed[2]["aot"]["status"] != "cached":
        pytest.skip(f"no ahead-of-time module here: {warmed[0]['aot'].get('error', '')}")
    jit = _drive(bundle_case, RPTCAL_AOT="0")
    aot = _drive(bundle_case)
    assert not aot["numba"]                   # a run with it never imports numba
    assert aot["digest"] == jit["digest"]     # the same bits as the JIT kernels


@compiled
def test_a_cold_cache_is_reported_and_a_warm_one_is_not(tmp_path, warmed):
    code = ("from rptcal.integrator import kernel_cache_cold; "
            "print(kernel_cache_cold('closed_loop'))")
    cold = _run(["-c", code], env={"NUMBA_CACHE_DIR": str(tmp_path)}, cwd=tmp_path)
    warm = _run(["-c", code], cwd=tmp_path)
    assert (cold.stdout.strip(), warm.stdout.strip()) == ("True", "False"), cold.stderr


def test_interpreted_kernels_need_no_warmup(tmp_path):
    res = _run(["-m", "rptcal", "warmup", "--json"], env={"RPTCAL_JIT": "0"}, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["backend"] == "python" and out["kernels"] == []
    assert "nothing to compile" in res.stderr


# --- results kept beside the kernels --------------------------------------------------------

def test_stored_arrays_are_computed_once_and_read_back_bit_for_bit(tmp_path, monkeypatch):
    import rptcal.kernel_cache as kc

    monkeypatch.setitem(kc._STATE, "cache_dir", str(tmp_path))
    calls = []

    def compute():
        calls.append(1)
        rng = np.random.default_rng(7)
        return {"a": rng.normal(size=(5, 5)), "poles": np.linalg.eigvals(rng.normal(size=(4, 4)))}

    first = kc.stored_arrays("probe", "key-1", compute)
    again = kc.stored_arrays("probe", "key-1", compute)
    other = kc.stored_arrays("probe", "key-2", compute)
    assert len(calls) == 2                     # key-1 once, key-2 once
    for name in first:
        assert again[name].dtype == first[name].dtype
        assert again[name].tobytes() == first[name].tobytes()
    assert other["a"].tobytes() == first["a"].tobytes()
    stored = next((tmp_path / "stored").glob("probe-*.npz"))
    stored.write_bytes(b"not an npz")          # a damaged file is computed again
    kc.stored_arrays("probe", "key-1", compute)
    assert len(calls) == 3


def test_the_observer_design_from_the_cache_is_the_computed_one():
    """The stored design equals scipy's solution computed afresh (ground truth: _computed)."""
    from rptcal.runtime import observer

    args = (0.9, 1e-3, 25.0, 2 * np.pi / 4096, 0.2, 0.5)
    observer._design.cache_clear()
    stored = observer._design(*args)             # from the kernel cache folder (or stored now)
    fresh = observer._computed(*args)
    for name, value in fresh.items():
        assert getattr(stored, name).tobytes() == value.tobytes(), name


# --- which modules name the kernel cache folder (rptcal.kernel_cache._is_kernel_source) ----------
_SOURCE_PIECES = ["@kernel", "kernel(", "rk4_kernel(", "numba.extending", "numba.extendings", "x", "_",
                  "9", " ", "(", "\n", ".", "@", "kern", "el", "numba", "extending", "#"]


def test_kernel_source_test_is_the_pattern_on_the_package_sources():
    """The literal search answers as the regular expression on every module of the package (the
    cache folder's name must not change with the faster test)."""
    from rptcal.kernel_cache import _KERNEL_SOURCE, _is_kernel_source

    root = Path(__file__).resolve().parents[1] / "rptcal"
    texts = [p.read_bytes() for p in root.rglob("*.py")]
    answers = [_is_kernel_source(t) for t in texts]
    assert answers == [bool(_KERNEL_SOURCE.search(t)) for t in texts]
    assert 5 < sum(answers) < len(texts)        # both kinds are there


def test_kernel_source_test_is_the_pattern_on_any_text():
    """Random texts made of the patterns' pieces, word characters around them and boundaries:
    the same answer as the regular expression (a missing or extra boundary check fails here)."""
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    from rptcal.kernel_cache import _KERNEL_SOURCE, _is_kernel_source

    @hypothesis.settings(max_examples=400, deadline=None)
    @hypothesis.given(st.lists(st.sampled_from(_SOURCE_PIECES), max_size=12))
    def check(pieces):
        text = "".join(pieces).encode()
        assert _is_kernel_source(text) == bool(_KERNEL_SOURCE.search(text))

    check()


# --- the folder name remembered by the sources' file-system signature ---------------------------

def _full_name(kc, monkeypatch) -> str:
    """The folder name computed from the sources' contents (every memo made to miss)."""
    monkeypatch.setattr(kc, "_memo_name", lambda parent, signature: None)
    monkeypatch.delitem(kc._STATE, "cache_dir", raising=False)
    try:
        return Path(kc.kernel_cache_dir()).name
    finally:
        monkeypatch.undo()


def test_the_remembered_folder_is_the_one_the_contents_name(tmp_path, monkeypatch):
    """Ground truth: the name from hashing every kernel source. A remembered name is used only for
    the same signature; a memo of another signature, a malformed one or one naming a missing
    folder is ignored and the name computed (and remembered) again."""
    import rptcal.kernel_cache as kc

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    truth = _full_name(kc, monkeypatch)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    parent = tmp_path / "rptcal"
    memo = parent / kc._MEMO
    signature, name = memo.read_text().split()
    assert name == truth and (parent / name).is_dir()
    reads = []                                    # the package's sources read
    real, package = Path.read_bytes, Path(kc.__file__).resolve().parent
    monkeypatch.setattr(Path, "read_bytes", lambda self: (package in self.parents
                                                          and reads.append(self)) or real(self))
    monkeypatch.delitem(kc._STATE, "cache_dir", raising=False)
    assert Path(kc.kernel_cache_dir()).name == truth and reads == []    # no source read
    for stale in (f"{'0' * 64} numba-0123456789abcdef\n", "garbage", f"{signature} numba-gone\n",
                  f"{signature} ../elsewhere\n"):
        memo.write_text(stale)
        monkeypatch.delitem(kc._STATE, "cache_dir", raising=False)
        reads.clear()
        assert Path(kc.kernel_cache_dir()).name == truth and reads     # computed again …
        assert memo.read_text().split() == [signature, truth]          # … and remembered


def test_the_signature_changes_when_a_file_is_written_even_with_its_old_times(tmp_path):
    """Contents, size and modification time kept (as ``cp -p`` or ``git archive`` keep them): the
    change time and so the signature change. A new file and a removed one change it too."""
    import time

    import rptcal.kernel_cache as kc

    (tmp_path / "pkg").mkdir()
    src = tmp_path / "pkg" / "a.py"
    src.write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    (tmp_path / "pkg" / "__pycache__").mkdir()
    (tmp_path / "pkg" / "__pycache__" / "junk.py").write_text("")
    files = kc._source_files(tmp_path)
    assert [rel for rel, _ in files] == ["b.py", "pkg/a.py"]          # __pycache__ left out
    before = kc._signature(b"s", tmp_path, files)
    assert kc._signature(b"s", tmp_path, kc._source_files(tmp_path)) == before
    assert kc._signature(b"t", tmp_path, files) != before             # numba / numpy versions
    st = src.stat()
    time.sleep(0.01)
    src.write_text("x = 2\n")                                         # same size
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns))                # old modification time
    assert src.stat().st_mtime_ns == st.st_mtime_ns
    assert kc._signature(b"s", tmp_path, kc._source_files(tmp_path)) != before
    again = kc._signature(b"s", tmp_path, kc._source_files(tmp_path))
    (tmp_path / "pkg" / "c.py").write_text("")
    added = kc._signature(b"s", tmp_path, kc._source_files(tmp_path))
    (tmp_path / "pkg" / "c.py").unlink()
    assert len({again, added}) == 2
    assert kc._signature(b"s", tmp_path, kc._source_files(tmp_path)) == again


def test_sources_are_ordered_as_pathlib_orders_them(tmp_path):
    """The folder name hashes the sources in pathlib's order (by component), as it always did:
    ``a/b.py`` before ``a.py`` although ``/`` sorts after ``.`` as a character."""
    import rptcal.kernel_cache as kc

    for rel in ("a.py", "a/b.py", "a_b.py", "ab/c.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("")
    got = [rel for rel, _ in kc._source_files(tmp_path)]
    paths = sorted(p for p in tmp_path.rglob("*.py"))
    assert got == [str(p.relative_to(tmp_path)) for p in paths]


_GIL_DRIVER = r"""
import json, sys, threading, time
import numpy as np
from rptcal.bundle import load
from rptcal.runtime.emulator import EmulatorParams
from rptcal.runtime.plant_file import load_plant
from rptcal.runtime.scenario import load_scenario
import rptcal.runtime.simulate
sim = sys.modules["rptcal.runtime.simulate"]
bundle, scenario, plant = sys.argv[1:4]
sc = load_scenario(scenario)
setup = sim.prepare_loop(sc, EmulatorParams.from_bundle(load(bundle), sc.mode, sc.fallhead),
                         load_plant(plant))
sim.closed_loop(setup.P, setup.S, setup.ref1, setup.ref2, setup.extra, 0, 0, setup.release_step,
                setup.trip_step, setup.out)               # bound (and numba loaded) beforehand
span = []

def loop():
    span.append(time.perf_counter())
    sim.closed_loop(setup.P, setup.S, setup.ref1, setup.ref2, setup.extra, 0, setup.n,
                    setup.release_step, setup.trip_step, setup.out)   # one call, all samples
    span.append(time.perf_counter())

ticks = []
worker = threading.Thread(target=loop)
worker.start()
while worker.is_alive():
    ticks.append(time.perf_counter())
worker.join()
a, b = span
bins = int((b - a) / 1e-3)                    # 1 ms bins of the call: those the main thread ran in
ran = {int((t - a) / 1e-3) for t in ticks if a < t < b}
print(json.dumps({"numba": "numba" in sys.modules, "seconds": b - a, "bins": bins,
                  "covered": len(ran & set(range(bins))) / max(1, bins)}))
"""


@compiled
@pytest.mark.parametrize("aot", ["1", "0"])
def test_kernels_release_the_gil_while_they_run(bundle_case, warmed, aot):
    """The closed loop called in a thread lets the main thread run Python meanwhile: the JIT
    kernels (``nogil=True``) and the ahead-of-time module's (built with ``release_gil``) alike.
    One call runs 30 s of samples (some 0.1 s). A kernel that held the GIL would leave the
    main thread none of the call's 1 ms bins (the module built without ``release_gil`` left
    it about 3 %); released, the main thread ticks in most of them, unless the machine's
    other load takes its core (measured 69–74 %; ≥ 15 % keeps 5× the held case's margin on
    a machine whose other test process competes for the second core)."""
    if aot == "1" and warmed[2]["aot"]["status"] != "cached":
        pytest.skip(f"no ahead-of-time module here: {warmed[0]['aot'].get('error', '')}")
    from test_runtime_helpers import scenario_text

    bundle, _, plant, tmp = bundle_case
    scenario = tmp / "pump-30s.toml"
    scenario.write_text(scenario_text("pump", duration=30.0, release_at=20.0, ppr=1024))
    res = _run(["-c", _GIL_DRIVER, str(bundle), str(scenario), str(plant)],
               env={"RPTCAL_AOT": aot}, cwd=tmp)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["numba"] is (aot == "0")           # the module ran, not numba's JIT
    assert out["bins"] >= 10 and out["covered"] >= 0.15, out


@pytest.mark.filterwarnings("ignore::numba.NumbaPendingDeprecationWarning")
def test_the_ahead_of_time_build_sets_release_gil_only_inside():
    pytest.importorskip("numba")
    from numba.pycc import compiler

    from rptcal.kernel_cache import _gil_released

    original = compiler.Flags
    assert not compiler.Flags().release_gil
    with _gil_released():
        assert compiler.Flags().release_gil
    assert compiler.Flags is original and not compiler.Flags().release_gil
