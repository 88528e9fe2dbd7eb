"""Issue #17 items 1 and 3: ``bundle export --format c`` and the C step against the Python step.

The C sources of an export are compiled into a shared library (``cc -O2 -fPIC -shared``) and
called through ctypes (:mod:`rptcal.codegen.c_library`); the reference is the Python step API
itself (:class:`rptcal.runtime.Emulator`, numba or plain Python), run live on the same inputs, so a
change of either side alone fails these tests. The inputs are those of every shipped scenario run
in closed loop (:func:`rptcal.runtime.simulate.simulate` against the synthetic rig's plant): the
run's speeds, shaft torques and the angles they integrate to, with the release where the scenario
has one, and injected faults (NaN, infinite and overspeed inputs) and resets.

The bundle is the newest shipped one with four-quadrant tables (``make demo`` writes it into
``bundles/``) or, without one, a bundle built here from the shipped datasets.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_runtime_helpers import friction_tables, truth_bundle, truth_tables
from typer.testing import CliRunner

import rptcal.bundle as B
from rptcal.cli import app
from rptcal.codegen import c_layout
from rptcal.codegen.c_export import (
    ExportIdentity,
    c_sources_from_params,
    export_params,
    write_c_sources,
)
from rptcal.codegen.c_library import OUTPUT_FIELDS, CEmulator, build_shared_library, find_compiler
from rptcal.errors import BundleError, ComputationError
from rptcal.io.fragment import make_fragment, write_fragment
from rptcal.runtime import Emulator, EmulatorOptions
from rptcal.runtime.conduit import C_FALLHEAD, CON_BASE
from rptcal.runtime.params import EmulatorParams
from rptcal.runtime.plant_file import load_plant
from rptcal.runtime.safety import FAULT_LAMBDA, FAULT_NONFINITE, FAULT_OVERSPEED
from rptcal.runtime.scenario import load_scenario
from rptcal.runtime.simulate import simulate
from rptcal.runtime.step import ES_SIZE

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "datasets" / "scenarios").glob("*.toml"))
#: The issue's target for the setpoints [N·m].
TOL = 1e-9
#: Which optional inputs each scenario's replay gives (shaft torques; angles: None, wrapped or
#: unwrapped), so that every input path is exercised.
INPUTS = {"pump.toml": (False, None), "turbine.toml": (True, None),
          "multisine.toml": (True, "unwrapped"), "pump-trip.toml": (True, "wrapped"),
          "load-rejection.toml": (True, "wrapped"), "turbine-startup.toml": (False, "wrapped")}
runner = CliRunner()

pytestmark = pytest.mark.skipif(find_compiler() is None,
                                reason="no C compiler (cc or $CC) to build the exported C step")


# --- fixtures ------------------------------------------------------------------------------------

def _complete(path: Path) -> bool:
    try:
        b = B.load(path)
        t = b.tables
        return all(m in t and t[m].four_quadrant is not None for m in ("pump", "turbine")) \
            and len(b.dtc) == 2
    except Exception:   # noqa: BLE001 - any unreadable or partial bundle is just not used
        return False


@pytest.fixture(scope="module")
def bundle(tmp_path_factory, truth, datasets_dir):
    """The newest shipped bundle with four-quadrant tables, else one built from the datasets."""
    shipped = sorted((ROOT / "bundles").glob("*-v[0-9]*.h5"), reverse=True)
    for path in shipped:
        if _complete(path):
            return B.load(path)
    from rptcal.commands.build_tables import build_tables

    tmp = tmp_path_factory.mktemp("c-bundle")
    truth_bundle(tmp / "truth", truth, reference="airgap")
    build_tables([datasets_dir / "cfd_runs.parquet"], rig=tmp / "truth" / "rig.toml",
                 output=tmp / "tables4q.h5")
    frags = [tmp / "tables4q.h5"] + [tmp / "truth" / n for n in
                                     ("fh.h5", "fe.h5", "inertia.h5", "dtc.h5")]
    return B.load(B.build(frags, tmp / "truth" / "rig.toml", "cexport", tmp / "bundles",
                          require_complete=True).path)


@pytest.fixture(scope="module")
def export(bundle, tmp_path_factory):
    """The bundle's C export (CLI defaults) and its shared library."""
    tmp = tmp_path_factory.mktemp("c-export")
    out = tmp / "src"
    write_c_sources(bundle, out)
    return out, build_shared_library(out, tmp / "librptcal.so")


def _library(tmp: Path, params_by_mode: dict, options: EmulatorOptions, tag: str) -> Path:
    """The shared library of an export of ``params_by_mode`` (a variant of the bundle)."""
    identity = ExportIdentity(name=f"variant-{tag}", version=1, content_sha256="0" * 64,
                              source="variant.h5")
    folder = tmp / tag
    folder.mkdir(parents=True)
    for name, data in c_sources_from_params(params_by_mode, options, identity).items():
        (folder / name).write_bytes(data)
    return build_shared_library(folder, tmp / f"lib{tag}.so")


@pytest.fixture(scope="module")
def runs(bundle):
    """Every shipped scenario run in closed loop: ``{name: (scenario, run, options)}``."""
    plant = load_plant(ROOT / "datasets" / "plant.toml")
    out = {}
    for path in SCENARIOS:
        sc = load_scenario(path)
        params = EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead)
        run = simulate(sc, params, plant, progress=False)
        ppr = plant.encoder_ppr if plant.encoder_ppr is not None else sc.plant.encoder_ppr
        out[path.name] = (sc, run, sc.emulator_options(ppr))
    return out


# --- replay --------------------------------------------------------------------------------------

@dataclasses.dataclass
class Inputs:
    """One replay: per sample the speeds [rad/s], optional shaft torques [N·m] and angles [rad],
    and events before a sample (``("reset", ω1, ω2, bumpless)``, ``("release",)``)."""

    w1: np.ndarray
    w2: np.ndarray
    shaft: tuple[np.ndarray, np.ndarray] | None = None
    theta: tuple[np.ndarray, np.ndarray] | None = None
    events: dict = dataclasses.field(default_factory=dict)


def _scenario_inputs(name: str, sc, run) -> Inputs:
    w1, w2 = np.array(run["omega1"], dtype=float), np.array(run["omega2"], dtype=float)
    use_shaft, angles = INPUTS.get(name, (True, "wrapped"))
    inp = Inputs(w1, w2)
    if use_shaft:
        inp.shaft = (np.array(run["tau1"], dtype=float), np.array(run["tau2"], dtype=float))
    if angles is not None:
        th = [np.cumsum(w) * sc.dt + 0.3 * (i + 1) for i, w in enumerate((w1, w2))]
        if angles == "wrapped":
            th = [np.mod(t + math.pi, 2.0 * math.pi) - math.pi for t in th]
        inp.theta = (th[0], th[1])
    inp.events[0] = [("reset", float(w1[0]), float(w2[0]), True)]
    if sc.release_at is not None:
        t = np.asarray(run["t"], dtype=float)
        k = int(np.searchsorted(t, sc.release_at - 1e-9 * sc.dt))
        inp.events.setdefault(k, []).append(("release",))
    return inp


def _replay(py: Emulator, c: CEmulator, inp: Inputs) -> tuple[np.ndarray, np.ndarray]:
    """Step the Python and the C emulator through the same inputs; one row of the 21 outputs
    per sample each."""
    n = inp.w1.size
    a = np.empty((n, len(OUTPUT_FIELDS)))
    b = np.empty((n, len(OUTPUT_FIELDS)))
    for k in range(n):
        for ev in inp.events.get(k, ()):
            if ev[0] == "reset":
                assert int(py.reset(ev[1], ev[2], bumpless=ev[3])) == c.reset(
                    ev[1], ev[2], bumpless=ev[3])
            else:
                py.release()
                c.release()
        w1, w2 = float(inp.w1[k]), float(inp.w2[k])
        kw = {}
        ts = th = None
        if inp.shaft is not None:
            ts = (float(inp.shaft[0][k]), float(inp.shaft[1][k]))
            kw.update(tau_shaft1=ts[0], tau_shaft2=ts[1])
        if inp.theta is not None:
            th = (float(inp.theta[0][k]), float(inp.theta[1][k]))
            kw.update(theta1=th[0], theta2=th[1])
        s1, s2, state = py.step(w1, w2, **kw)
        a[k] = (s1, s2, *state)
        b[k] = c.step(w1, w2, ts, th)
    return a, b


def _agree(a: np.ndarray, b: np.ndarray, what: str) -> float:
    """Assert the outputs agree: setpoints within TOL [N·m], every other field within TOL
    relative (NaN where the other is NaN), the flags equal. Returns the largest setpoint
    difference [N·m]."""
    assert a.shape == b.shape
    both_nan = np.isnan(a) & np.isnan(b)
    diff = np.where(both_nan, 0.0, np.abs(a - b))
    scale = np.maximum(1.0, np.abs(np.where(both_nan, 0.0, a)))
    bad = ~(diff <= TOL * scale)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise AssertionError(f"{what}: sample {k}, {OUTPUT_FIELDS[j]}: Python {a[k, j]!r}, "
                             f"C {b[k, j]!r} ({int(bad.sum())} values differ)")
    assert np.array_equal(a[:, 18:], b[:, 18:]), f"{what}: flags differ"
    return float(np.max(diff[:, :2]))


def _states_agree(py: Emulator, c: CEmulator, what: str) -> None:
    s_py = np.asarray(py.S, dtype=float)
    assert s_py.size == c.S.size == ES_SIZE
    ok = (s_py == c.S) | (np.isnan(s_py) & np.isnan(c.S)) | \
        (np.abs(s_py - c.S) <= TOL * np.maximum(1.0, np.abs(s_py)))
    assert ok.all(), f"{what}: state slots {np.flatnonzero(~ok).tolist()} differ"


# --- the export ----------------------------------------------------------------------------------

def test_export_folder_has_the_sources_hash_options_and_builds(bundle, export):
    folder, lib = export
    names = {p.name for p in folder.iterdir()}
    assert {"rptcal_emulator.h", "rptcal_config.h", "rptcal_layout.h", "rptcal_internal.h",
            "rptcal_params.c", "rptcal_hydraulics.c", "rptcal_emulator.c", "rptcal_example.c",
            "Makefile", "README.md", ".rptcal-output.json"} <= names
    readme = (folder / "README.md").read_text()
    assert bundle.content_sha256 in readme and "estimator" in readme and "1 kHz" in readme
    params_c = (folder / "rptcal_params.c").read_text()
    assert f'rptcal_param_sha256[] = "{bundle.content_sha256}"' in params_c
    # the C API of the issue, names and signatures (the FMU wrapper codes against them)
    header = re.sub(r"\s+", " ", (folder / "rptcal_emulator.h").read_text())
    for decl in ("int rptcal_init(rptcal_emulator *e, int mode, double fallhead);",
                 "int rptcal_reset(rptcal_emulator *e, double omega1, double omega2, int bumpless);",
                 "void rptcal_step(rptcal_emulator *e, double omega1, double omega2, const double "
                 "*tau_shaft, const double *theta, rptcal_output *out);",
                 "void rptcal_release(rptcal_emulator *e);",
                 "int rptcal_fault(const rptcal_emulator *e);",
                 "const char *rptcal_bundle_sha256(void);", "double rptcal_dt(void);",
                 "#define RPTCAL_PUMP 0", "#define RPTCAL_TURBINE 1"):
        assert decl in header, decl
    emu = CEmulator(lib, "pump", 5.0, folder=folder)
    assert emu.sha256 == bundle.content_sha256
    assert emu.dt == 1e-3 and json.loads(emu.options_json) == dataclasses.asdict(EmulatorOptions())
    # no allocation, no stdio, only libm in the step's objects (undefined symbols of the library)
    nm = shutil.which("nm")
    listed = subprocess.run([nm, "-u", "-D", str(lib)], capture_output=True, text=True,
                            check=False) if nm is not None else None
    if listed is not None and listed.returncode == 0:       # GNU nm (not every nm has -D)
        names_u = {ln.split()[-1].split("@")[0] for ln in listed.stdout.splitlines() if ln.strip()}
        assert "atan2" in names_u or "pow" in names_u, names_u      # it lists the imports
        assert not names_u & {"malloc", "calloc", "realloc", "free", "printf", "fprintf"}, names_u
    make = shutil.which("make")
    if make is not None:      # the export's own Makefile: library and example, warning-free
        build = folder.parent / "make"
        shutil.copytree(folder, build)
        done = subprocess.run([make, "-s", "CFLAGS=-std=c99 -O1 -Wall -Wextra -pedantic -Werror"],
                              cwd=build, capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        ran = subprocess.run([str(build / "rptcal_example"), "pump", "5", "120", "114", "50"],
                             capture_output=True, text=True, check=False)
        assert ran.returncode == 0 and "fault 0" in ran.stdout, ran.stderr


def test_layout_header_is_the_python_constants(export):
    folder, _ = export
    text = (folder / "rptcal_layout.h").read_text()
    defined = dict(re.findall(r"^#define (\w+) (.+?)(?:  /\*.*)?$", text, re.MULTILINE))
    from rptcal.runtime import conduit, observer, step

    for module, name in ((step, "SR_OX"), (step, "E_DT"), (conduit, "C_FALLHEAD"),
                         (observer, "O_HORIZON"), (step, "ES_SIZE")):
        assert int(defined[name]) == getattr(module, name)
    assert _c_float(defined["THETA_REBASE"]) == step._THETA_REBASE
    assert _c_float(defined["RPTCAL_PI"]) == math.pi


def _c_float(text: str) -> float:
    """The value of a C double literal as written by c_layout (decimal or hexadecimal)."""
    text = text.strip("()")
    return float.fromhex(text) if "x" in text else float(text)


@pytest.mark.parametrize("x", [0.0, -0.0, 1.0, -12.0, 0.1, 1e-300, 5e-324, 1.7976931348623157e308,
                               math.pi, -2.5e-7, 2.0**53 + 2.0])
def test_c_literals_are_exact(x):
    back = _c_float(c_layout.c_double(x))
    assert back == x and math.copysign(1.0, back) == math.copysign(1.0, x)
    assert c_layout.c_double(math.nan) == "NAN" and c_layout.c_double(-math.inf) == "-INFINITY"


def test_parameters_are_the_python_buffer_bit_for_bit(bundle, export):
    folder, lib = export
    for mode, fallhead in (("pump", 5.0), ("turbine", 7.0)):
        py = Emulator.from_bundle(bundle.path, mode, fallhead)
        c = CEmulator(lib, mode, fallhead, folder=folder)
        p = np.asarray(py.P, dtype=float)
        assert c.P[CON_BASE + C_FALLHEAD] == fallhead
        assert np.array_equal(p, c.P[:p.size], equal_nan=True)
        finite = np.isfinite(p)
        assert np.array_equal(p[finite].view(np.uint64), c.P[:p.size][finite].view(np.uint64))
        assert not np.any(c.P[p.size:])


def test_export_refuses_a_buffer_that_depends_on_the_fallhead_elsewhere(bundle, monkeypatch):
    """The fallhead is one slot set at rptcal_init; were any other slot to depend on it, the
    exported buffer would be wrong at every other fallhead, so the export refuses."""
    import rptcal.runtime.step as step
    from rptcal.codegen.c_export import mode_buffer

    params = EmulatorParams.from_bundle(bundle, "pump", 5.0)
    base = mode_buffer(params, EmulatorOptions())
    assert base[CON_BASE + C_FALLHEAD] == 0.0
    original = step.pack_emulator

    def leaky(pack, p, options):
        original(pack, p, options)
        pack.set(step.EMU_BASE + step.E_RUNNER + 11, p.fallhead)     # a spare slot

    monkeypatch.setattr(step, "pack_emulator", leaky)
    with pytest.raises(ComputationError, match="depends on the fallhead"):
        mode_buffer(params, EmulatorOptions())


def test_init_refuses_bad_mode_and_fallhead_and_step_before_init(export):
    folder, lib = export
    c = CEmulator(lib, "pump", 5.0, folder=folder)
    assert c.init(2, 5.0) == -1 and c.init(-1, 5.0) == -1
    for bad in (math.nan, -1.0, math.inf):
        assert c.init("pump", bad) == -2
    out = dict(zip(OUTPUT_FIELDS, c.step(100.0, 90.0), strict=True))   # not initialised
    assert out["fault"] == FAULT_NONFINITE and out["tau_set1"] == 0.0 and c.fault != 0
    assert c.reset(100.0, 90.0) == -1
    assert c.init("turbine", 0.0) == 0 and c.fault == 0


# --- equivalence ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", [p.name for p in SCENARIOS])
def test_every_scenario_agrees_with_the_python_step(name, bundle, export, runs):
    folder, lib = export
    sc, run, options = runs[name]
    assert options == EmulatorOptions(), "the export's options are the scenario's"
    inp = _scenario_inputs(name, sc, run)
    py = Emulator(EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead), options)
    c = CEmulator(lib, sc.mode, sc.fallhead, folder=folder)
    a, b = _replay(py, c, inp)
    assert _agree(a, b, name) <= TOL
    _states_agree(py, c, name)
    # the replay is not trivial: it moves, and the trips go through zero (four-quadrant lookup)
    assert np.ptp(a[:, 0]) > 1.0 and np.all(a[:, 19] == 0)
    if sc.trip_at is not None and sc.mode == "pump":
        assert a[:, 2].min() < 0.0 < a[:, 2].max()


def test_faults_resets_and_non_finite_inputs_agree(bundle, export, runs):
    folder, lib = export
    sc, run, options = runs["pump-trip.toml"]
    n = 6000
    inp = _scenario_inputs("pump-trip.toml", sc, run)
    inp = Inputs(inp.w1[:n].copy(), inp.w2[:n].copy(), tuple(s[:n].copy() for s in inp.shaft),
                 tuple(t[:n].copy() for t in inp.theta))
    wmax = bundle.rig.limits.omega_max
    inp.w1[0] = math.nan                       # the first step, before any reset: auto reset
    inp.w1[300] = math.nan
    inp.w2[1200] = 1.5 * wmax                  # overspeed
    inp.shaft[0][2500] = math.nan
    inp.theta[1][3500] = math.inf
    inp.w1[4200] = -math.inf
    for k, bumpless in ((100, False), (800, False), (1500, True), (2900, True), (3700, True)):
        inp.events[k] = [("reset", float(inp.w1[k]), float(inp.w2[k]), bumpless)]
    inp.events[4600] = [("reset", math.nan, math.nan, True)]     # a reset without speeds
    inp.events[5200] = [("release",)]
    py = Emulator(EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead), options)
    c = CEmulator(lib, sc.mode, sc.fallhead, folder=folder)
    a, b = _replay(py, c, inp)
    assert _agree(a, b, "faults") <= TOL
    _states_agree(py, c, "faults")
    fault = a[:, 19].astype(int)
    assert fault[0] & FAULT_NONFINITE and fault[50] & FAULT_NONFINITE and fault[200] == 0
    assert fault[300] & FAULT_NONFINITE and fault[1200] & FAULT_OVERSPEED
    assert fault[2500] & FAULT_NONFINITE and fault[3500] & FAULT_NONFINITE
    assert fault[4200] & FAULT_NONFINITE and fault[4599] and fault[4700] == 0
    assert np.all(np.isfinite(b[:, :2])) and np.all(np.abs(b[:, :2]) <= bundle.rig.limits.torque_max)
    # a fault ramps the setpoint towards zero
    assert abs(a[799, 0]) < abs(a[299, 0]) or a[299, 0] == 0.0


def test_variants_of_the_step_agree(bundle, export, runs, truth, tmp_path):
    """The other paths of the step: no four-quadrant tables (the λ watchdog trips in the pump
    trip), the filtered dω/dt with the quasi-static flow and the Colebrook friction factor, no DTC
    map on one drive, the shaft reference and an unknown inertia split."""
    sc, run, _ = runs["pump-trip.toml"]
    trip = _scenario_inputs("pump-trip.toml", sc, run)
    n = 5000
    short = Inputs(trip.w1[:n], trip.w2[:n], tuple(s[:n] for s in trip.shaft),
                   tuple(t[:n] for t in trip.theta), {0: trip.events[0]})
    p = EmulatorParams.from_bundle(bundle, "pump", sc.fallhead)
    rig = p.rig
    quasi = dataclasses.replace(rig, conduit=dataclasses.replace(
        rig.conduit, water_inertia=False, friction_factor="colebrook"))
    im = friction_tables(truth, "im")
    j_im = tuple(0.55 * j for j in p.J_b)
    cases = {
        "no4q": (dataclasses.replace(p, tables=dataclasses.replace(p.tables, four_quadrant=None)),
                 EmulatorOptions()),
        "derivative": (dataclasses.replace(p, rig=quasi), EmulatorOptions(
            estimator="derivative", derivative_filter=0.01, lambda_fault_time=0.2)),
        "mixed": (dataclasses.replace(p, dtc=(p.dtc[0], None), airgap=(False, True),
                                      J_im=(j_im[0], None), friction_im=(None, im[1])),
                  EmulatorOptions(prediction=False, observer_bandwidth=10.0, drive_lag=0.006,
                                  fault_ramp_time=0.0)),
        "quasi4q": (dataclasses.replace(p, rig=quasi, J_im=j_im, friction_im=im),
                    EmulatorOptions(use_shaft_torque=True)),
    }
    # standstill with signed zeros: the dω/dt estimator hands the speeds to the model as they
    # are, atan2 tells -0.0 from +0.0 (ψ = 0 or ±π), and the RK4 stages turn -0.0 into +0.0, so
    # the C step's per-speed context is recomputed between the stages (exercised here; with the
    # shipped tables both give the same values at ω = 0)
    z = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (5.0, -0.0), (-0.0, -3.0)]
    zw = np.array([z[(k // 40) % len(z)] for k in range(480)])
    zeros = Inputs(zw[:, 0], zw[:, 1], events={0: [("reset", 0.0, 0.0, True)]})
    cases["zeros"] = (p, EmulatorOptions(estimator="derivative", derivative_filter=0.0))
    seen_faults = set()
    for tag, (params, options) in cases.items():
        lib = _library(tmp_path, {"pump": params}, options, tag)
        py = Emulator(params, options)
        c = CEmulator(lib, "pump", sc.fallhead)
        assert c.init("turbine", 5.0) == -1 and c.init("pump", sc.fallhead) == 0
        a, b = _replay(py, c, zeros if tag == "zeros" else short)
        assert _agree(a, b, tag) <= TOL
        assert np.array_equal(a, b, equal_nan=True) or tag != "zeros", "signed zeros differ"
        _states_agree(py, c, tag)
        seen_faults |= set(np.unique(a[:, 19]).astype(int).tolist())
    assert FAULT_LAMBDA in seen_faults        # the old-bundle behaviour: no silent λ outside


# --- bad input -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def partial_bundles(tmp_path_factory, truth):
    """Bundles that lack one thing each: ``{what: path}``."""
    tmp = tmp_path_factory.mktemp("c-partial")
    truth_bundle(tmp / "truth", truth)
    frag = {n: tmp / "truth" / f"{n}.h5" for n in ("tables", "fh", "fe", "inertia", "dtc")}
    rig = tmp / "truth" / "rig.toml"
    tree = {k: v for k, v in truth_tables(truth).to_tree().items() if "turbine" not in k}
    (tmp / "src.txt").write_text("pump only\n")
    pump_only = write_fragment(tmp / "pump.h5", make_fragment("tables", tree, [tmp / "src.txt"]))
    sets = {"dtc": ["tables", "fh", "fe", "inertia"], "inertia": ["tables", "fh", "fe", "dtc"],
            "friction": ["tables", "fe", "inertia", "dtc"]}
    out = {what: B.build([frag[n] for n in names], rig, f"no-{what}", tmp / what).path
           for what, names in sets.items()}
    out["turbine"] = B.build([pump_only, frag["fh"], frag["fe"], frag["inertia"], frag["dtc"]],
                             rig, "no-turbine", tmp / "turbine").path
    return out


@pytest.mark.parametrize("what, needle", [("dtc", "/dtc/runner1"),
                                          ("inertia", "/inertia/hydraulic/runner1"),
                                          ("friction", "/friction/hydraulic/runner1"),
                                          ("turbine", "/tables/turbine")])
def test_export_of_an_incomplete_bundle_is_one_error_line(what, needle, partial_bundles,
                                                          tmp_path):
    out = tmp_path / "c"
    res = runner.invoke(app, ["bundle", "export", str(partial_bundles[what]), "--format", "c",
                              "-o", str(out)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and needle in lines[-1], res.stderr
    assert "Traceback" not in res.stderr and not out.exists()
    assert not list(tmp_path.iterdir())                         # no partial output, no temp
    with pytest.raises(BundleError):
        export_params(B.load(partial_bundles[what]))


def test_cli_export_refuses_to_overwrite_and_replaces_only_an_export(bundle, tmp_path):
    out = tmp_path / "c"
    args = ["bundle", "export", str(bundle.path), "--format", "c", "-o", str(out)]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["format"] == "c" and (out / "rptcal_params.c").is_file()
    res = runner.invoke(app, args)
    assert res.exit_code == 1 and "output exists" in res.stderr
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep\n")
    res = runner.invoke(app, [*args[:-1], str(other), "--force"])
    assert res.exit_code == 1 and "not an earlier output" in res.stderr
    assert (other / "notes.txt").read_text() == "keep\n"
    res = runner.invoke(app, ["bundle", "export", str(bundle.path), "--format", "cpp", "-o",
                              str(tmp_path / "x")])
    assert res.exit_code == 2


def test_unshared_axes_and_undescribed_nodes_agree(bundle, runs, tmp_path):
    """The paths of the four-quadrant lookup the shipped tables do not take: runners on different
    breakpoints (each locates its own cell; shipped runners share them, so x and ψ are located
    once) and a table with undescribed (NaN) nodes (the checked lookup; shipped tables are
    finite), with the water column and with the quasi-static flow."""
    from types import SimpleNamespace

    sc, run, _ = runs["pump-trip.toml"]
    trip = _scenario_inputs("pump-trip.toml", sc, run)
    n = 6000
    short = Inputs(trip.w1[:n], trip.w2[:n], tuple(s[:n] for s in trip.shaft),
                   tuple(t[:n] for t in trip.theta), {0: trip.events[0]})
    p = EmulatorParams.from_bundle(bundle, "pump", sc.fallhead)
    fq = p.tables.four_quadrant
    r1, r2 = fq.runner1, fq.runner2
    wb = np.array(r1.WB, dtype=float)
    j = np.flatnonzero((r1.psi > -2.6) & (r1.psi < -2.0))
    wb[np.ix_(j, np.arange(0, r1.x.size, 3))] = math.nan         # undescribed nodes
    x2 = np.concatenate([r2.x[:1], r2.x[1:-1] + 0.003, r2.x[-1:]])
    p2 = np.concatenate([r2.psi[:1], r2.psi[1:-1] - 0.004, r2.psi[-1:]])
    ns = SimpleNamespace(
        runner1=SimpleNamespace(x=r1.x, psi=r1.psi, WH=r1.WH, WB=wb, source=r1.source),
        runner2=SimpleNamespace(x=x2, psi=p2, WH=r2.WH, WB=r2.WB, source=r2.source))
    odd = dataclasses.replace(p, tables=dataclasses.replace(p.tables, four_quadrant=ns))
    quasi = dataclasses.replace(odd.rig, conduit=dataclasses.replace(odd.rig.conduit,
                                                                     water_inertia=False))
    described = []
    for tag, params in (("odd4q", odd), ("odd4q-quasi", dataclasses.replace(odd, rig=quasi))):
        lib = _library(tmp_path, {"pump": params}, EmulatorOptions(), tag)
        py = Emulator(params, EmulatorOptions())
        c = CEmulator(lib, "pump", sc.fallhead)
        a, b = _replay(py, c, short)
        assert _agree(a, b, tag) <= TOL
        assert np.array_equal(a, b, equal_nan=True), f"{tag}: not bit for bit"
        _states_agree(py, c, tag)
        described.append(a[:, 18])
    # the undescribed nodes are met: some samples are not described
    assert any(np.any(d == 0) for d in described)
