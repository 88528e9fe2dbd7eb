"""The FMI 2.0 co-simulation FMU of ``bundle export --format fmu`` (issue #17 item 2, SPEC §7.3).

Ground truth: the Python step API (``rptcal.runtime.Emulator``) on the speeds (and shaft torques)
recorded in the shipped pump and turbine scenarios, run in closed loop against the shipped plant;
the FMU, built from the C export and simulated by FMPy, must give the same setpoints within
1e-9 N·m. FMPy validates the modelDescription; the bundle's hash is read from the HDF5 file
itself. Skipped without FMPy; the tests that run the binary are skipped without a C compiler.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_runtime_helpers import truth_bundle

fmpy = pytest.importorskip("fmpy", reason="FMPy is not installed (pip install fmpy)")

from fmpy.validation import validate_fmu  # noqa: E402

from rptcal.codegen.fmi import host_build  # noqa: E402
from rptcal.codegen.fmu import write_fmu  # noqa: E402
from rptcal.errors import InputError, OutputExistsError  # noqa: E402
from rptcal.runtime import Emulator, load_scenario, simulate  # noqa: E402
from rptcal.runtime.params import EmulatorParams  # noqa: E402
from rptcal.runtime.plant_file import load_plant  # noqa: E402

HAVE_CC = shutil.which((os.environ.get("CC") or "cc").split()[0]) is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler (cc or $CC) on this machine")
DT = 1e-3
#: Setpoints of the FMU and of the Python step must agree to this [N·m].
TOL = 1e-9
OUTPUTS = ["tau_set1", "tau_set2", "Q", "lambda1", "lambda2", "tau_h1", "tau_h2", "fault",
           "extrapolated", "inside"]


@pytest.fixture(scope="module")
def bundle(truth, tmp_path_factory):
    """The truth bundle with the drivetrains' IM/AF-PMSM inertia split, so that the load
    observer uses the shaft torques (``fit-friction``'s step inertias ``J_im``, ``J_pmsm``)."""
    import rptcal.bundle as B
    from rptcal.synth.rig_model import ReferenceRig

    tmp = tmp_path_factory.mktemp("fmu_bundle")
    truth_bundle(tmp, truth, "airgap")
    rr = ReferenceRig.from_truth(truth)
    with h5py.File(tmp / "fe.h5", "a") as f:
        for i, train in enumerate(rr.emulator):
            g = f[f"friction/emulator/runner{i + 1}"]
            g.attrs["J_im"] = float(train.inertia_im)
            g.attrs["J_pmsm"] = float(train.inertia - train.inertia_im)
    frags = sorted(tmp.glob("*.h5"))
    return B.build(frags, tmp / "rig.toml", "truth-split", tmp / "bundles",
                   require_complete=True).path


@pytest.fixture(scope="module")
def sha(bundle):
    with h5py.File(bundle, "r") as f:
        v = f.attrs["content_sha256"]
    return v.decode() if isinstance(v, bytes) else str(v)


@pytest.fixture(scope="module")
def fmu(bundle, tmp_path_factory):
    if not HAVE_CC:
        pytest.skip("no C compiler (cc or $CC) on this machine")
    path, warnings = write_fmu(bundle, tmp_path_factory.mktemp("fmu") / "emulator.fmu")
    assert warnings == []
    return path


@pytest.fixture(scope="module")
def recorded(bundle, datasets_dir):
    """Speeds and shaft torques of the shipped pump and turbine runs (20 s each)."""
    from rptcal.bundle import load

    b = load(bundle)
    plant = load_plant(datasets_dir / "plant.toml")
    out = {}
    for name in ("pump", "turbine"):
        sc = load_scenario(datasets_dir / "scenarios" / f"{name}.toml")
        run = simulate(sc, EmulatorParams.from_bundle(b, sc.mode, sc.fallhead), plant,
                       progress=False)
        assert run.first_fault() is None
        out[name] = (sc, {k: np.asarray(run[k], dtype=float)
                          for k in ("t", "omega1", "omega2", "tau1", "tau2")})
    return out


def _python_reference(bundle, sc, w1, w2, s1, s2, release, shaft: bool):
    """The Python step API on the inputs: bumpless reset at the first speeds, one step each."""
    emu = Emulator.from_bundle(bundle, sc.mode, sc.fallhead)
    emu.reset(w1[0], w2[0], bumpless=True)
    out = {k: np.empty(len(w1)) for k in OUTPUTS}
    released = False
    for k in range(len(w1)):
        if release[k] and not released:
            emu.release()
            released = True
        if shaft:
            a, b, st = emu.step(w1[k], w2[k], tau_shaft1=s1[k], tau_shaft2=s2[k])
        else:
            a, b, st = emu.step(w1[k], w2[k])
        out["tau_set1"][k], out["tau_set2"][k] = a, b
        for name in OUTPUTS[2:]:
            out[name][k] = float(getattr(st, name))
    return out


# --------------------------------------------------------------------------------------------------
# modelDescription and layout
# --------------------------------------------------------------------------------------------------


@needs_cc
def test_fmu_validates_and_describes_the_bundle(fmu, sha):
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    assert md.fmiVersion == "2.0" and md.modelExchange is None
    cs = md.coSimulation
    assert cs.modelIdentifier == "truth_split_v0001"
    assert cs.canHandleVariableCommunicationStepSize and not cs.canGetAndSetFMUstate
    assert float(md.defaultExperiment.stepSize) == DT
    assert sha in md.description
    names = zipfile.ZipFile(fmu).namelist()
    assert f"binaries/{fmpy.platform}/{cs.modelIdentifier}{fmpy.sharedLibraryExtension}" in names
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert set(files) == {"rptcal_fmu.c", "rptcal_emulator.c", "rptcal_hydraulics.c",
                          "rptcal_params.c"}
    assert all(f"sources/{f}" in names for f in files)
    v = {x.name: x for x in md.modelVariables}
    spec = {"omega1": ("input", "rad/s"), "omega2": ("input", "rad/s"),
            "tau_shaft1": ("input", "N.m"), "tau_shaft2": ("input", "N.m"),
            "mode": ("parameter", None), "fallhead": ("parameter", "m"),
            "tau_set1": ("output", "N.m"), "tau_set2": ("output", "N.m"),
            "fault": ("output", None), "Q": ("output", "m3/s"), "lambda1": ("output", "1"),
            "lambda2": ("output", "1"), "tau_h1": ("output", "N.m"),
            "tau_h2": ("output", "N.m"), "extrapolated": ("output", None)}
    for name, (causality, unit) in spec.items():
        assert v[name].causality == causality, name
        assert v[name].unit == unit, name
        if causality == "parameter":
            assert v[name].variability == "fixed"
        if causality == "output":
            assert v[name].variability == "discrete" and v[name].initial == "exact"
    assert v["mode"].type == "Enumeration" and v["fault"].type == "Integer"
    assert {i.name: i.value for i in v["mode"].declaredType.items} == {"pump": "0",
                                                                        "turbine": "1"}
    assert v["bundle_sha256"].start == sha
    units = {u.name for u in md.unitDefinitions}
    assert {x.unit for x in md.modelVariables if x.unit} <= units


# --------------------------------------------------------------------------------------------------
# FMPy simulation against the Python step API
# --------------------------------------------------------------------------------------------------


@needs_cc
@pytest.mark.parametrize("name,shaft", [("pump", False), ("turbine", True)],
                         ids=["pump", "turbine-shaft-torque"])
def test_20_s_simulation_gives_the_setpoints_of_the_python_step(fmu, bundle, recorded, name,
                                                                shaft):
    sc, r = recorded[name]
    n = len(r["t"])
    assert r["t"][-1] == pytest.approx(20.0)
    # the time grid of FMPy (start + k·h), so that its linear input interpolation hits the samples
    t = np.arange(n) * DT
    release = t >= sc.release_at - 1e-9
    sig = np.zeros(n, dtype=[("time", float), ("omega1", float), ("omega2", float),
                             ("tau_shaft1", float), ("tau_shaft2", float), ("release", np.bool_)])
    sig["time"], sig["release"] = t, release
    sig["omega1"], sig["omega2"] = r["omega1"], r["omega2"]
    sig["tau_shaft1"], sig["tau_shaft2"] = r["tau1"], r["tau2"]
    res = fmpy.simulate_fmu(
        str(fmu), start_time=0.0, stop_time=float(t[-1]), output_interval=DT, input=sig,
        start_values={"mode": 0 if sc.mode == "pump" else 1, "fallhead": sc.fallhead,
                      "use_shaft_torque": shaft},
        output=[*OUTPUTS, "omega1", "omega2", "tau_shaft1"])
    assert len(res) == n
    # the outputs at t_k+1 answer the inputs at t_k; the FMU received exactly the recorded speeds
    np.testing.assert_array_equal(res["omega1"][1:], r["omega1"][:-1])
    np.testing.assert_array_equal(res["omega2"][1:], r["omega2"][:-1])
    ref = _python_reference(bundle, sc, r["omega1"][:-1], r["omega2"][:-1], r["tau1"][:-1],
                            r["tau2"][:-1], release[:-1], shaft)
    for k in ("tau_set1", "tau_set2", "tau_h1", "tau_h2"):
        assert np.max(np.abs(res[k][1:] - ref[k])) <= TOL, k
    for k in ("Q", "lambda1", "lambda2"):
        np.testing.assert_allclose(res[k][1:], ref[k], rtol=1e-12, atol=1e-15, err_msg=k)
    for k in ("fault", "extrapolated", "inside"):
        np.testing.assert_array_equal(res[k][1:].astype(int), ref[k].astype(int), err_msg=k)
    # the run is not trivial: setpoints that move, a release, a healthy emulator
    assert np.ptp(ref["tau_set1"]) > 10.0 and np.all(ref["tau_h1"][release[:-1]][1:] == 0.0)
    assert res["tau_set1"][0] == 0.0 and res["fault"].max() == 0
    if shaft:   # the shaft torques reach the observer: without them the setpoints differ
        alone = _python_reference(bundle, sc, r["omega1"][:-1], r["omega2"][:-1], None, None,
                                  release[:-1], False)
        assert np.max(np.abs(alone["tau_set1"] - ref["tau_set1"])) > 1e-3


# --------------------------------------------------------------------------------------------------
# The FMI calls one by one
# --------------------------------------------------------------------------------------------------


class _Slave:
    """The FMU's binary through FMPy's low-level FMU2Slave, with its log messages collected."""

    def __init__(self, path: Path, tmp: Path):
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        unzipped = fmpy.extract(str(path), str(tmp / "unzipped"))
        self.md = fmpy.read_model_description(unzipped)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[str] = []

        def logger(env, name, status, category, message):
            self.messages.append(message.decode())

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.cb = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="emu")
        self.fmu.instantiate(callbacks=cb)

    def status(self, function: str, *args) -> int:
        """Call an fmi2 function directly and return its status (no exception)."""
        f = getattr(self.fmu.dll, function)
        return f(self.fmu.component, *args)

    def refs(self, *names):
        return (ctypes.c_uint * len(names))(*(self.vr[n] for n in names))


@needs_cc
def test_fmi_calls_samples_and_refusals(fmu, bundle, sha, tmp_path):
    s = _Slave(fmu, tmp_path)
    f = s.fmu
    assert f.getString([s.vr["bundle_sha256"]])[0].decode() == sha    # from the compiled params
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([s.vr["omega1"], s.vr["omega2"], s.vr["fallhead"]], [118.0, 112.0, 5.0])
    f.exitInitializationMode()
    # a fixed parameter after the initialisation, an output, an unknown reference: fmi2Error
    one = (ctypes.c_double * 1)(4.0)
    assert s.status("fmi2SetReal", s.refs("fallhead"), ctypes.c_size_t(1), one) == 3
    assert "fallhead is a fixed parameter" in s.messages[-1]
    f.reset()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([s.vr["omega1"], s.vr["omega2"], s.vr["fallhead"]], [118.0, 112.0, 5.0])
    f.exitInitializationMode()
    assert s.status("fmi2SetReal", s.refs("tau_set1"), ctypes.c_size_t(1), one) == 3
    assert "tau_set1 is an output" in s.messages[-1]
    f.reset()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([s.vr["omega1"], s.vr["omega2"], s.vr["fallhead"]], [118.0, 112.0, 5.0])
    f.exitInitializationMode()
    # communication steps of 2.5 and 1.5 samples: samples at t_k < t + h, inputs held
    speeds = [(118.0, 112.0), (119.0, 112.5)]
    f.doStep(0.0, 2.5 * DT)
    got = [f.getReal([s.vr["tau_set1"], s.vr["tau_set2"]])]
    f.setReal([s.vr["omega1"], s.vr["omega2"]], list(speeds[1]))
    f.doStep(2.5 * DT, 1.5 * DT)
    got.append(f.getReal([s.vr["tau_set1"], s.vr["tau_set2"]]))
    f.doStep(4 * DT, 0.4 * DT)                                  # the sample at t_4 = 4·Δt
    got.append(f.getReal([s.vr["tau_set1"], s.vr["tau_set2"]]))
    f.doStep(4.4 * DT, 0.4 * DT)                                # no sample: outputs held
    got.append(f.getReal([s.vr["tau_set1"], s.vr["tau_set2"]]))
    emu = Emulator.from_bundle(bundle, "pump", 5.0)
    emu.reset(*speeds[0], bumpless=True)
    ref = [emu.step(*speeds[0])[:2] for _ in range(3)][-1:]     # samples 0, 1, 2
    ref.append(emu.step(*speeds[1])[:2])                        # sample 3
    ref.append(emu.step(*speeds[1])[:2])                        # sample 4
    ref.append(ref[-1])
    assert np.max(np.abs(np.array(got) - np.array(ref))) <= TOL
    # debug logging of the events: the samples of each step
    f.setDebugLogging(True, ["logEvents"])
    f.doStep(4.8 * DT, 1.2 * DT)
    assert s.messages[-1].startswith("step ") and "1 sample(s), fault 0" in s.messages[-1]
    with pytest.raises(Exception, match="status 3"):
        f.setDebugLogging(True, ["logEverything"])
    assert "unknown log category" in s.messages[-1]
    # going back in time is refused, the instance survives a reset
    f.reset()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()                  # speeds 0: a warning, the emulator starts anyway
    assert any("no steady flow" in m for m in s.messages[-2:]), s.messages[-2:]
    f.doStep(0.0, DT)
    assert s.status("fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(DT), ctypes.c_int(1)) == 3
    assert "not the end of the last step" in s.messages[-1]
    f.reset()
    f.freeInstance()
    # an FMU whose GUID is not that of its modelDescription is not instantiated
    from fmpy.fmi2 import FMU2Slave

    other = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                      unzipDirectory=s.fmu.unzipDirectory,
                      modelIdentifier=s.md.coSimulation.modelIdentifier, instanceName="other")
    with pytest.raises(Exception, match="Failed to instantiate"):
        other.instantiate(callbacks=s.cb)
    assert "GUID" in s.messages[-1]


@needs_cc
@pytest.mark.parametrize("start,message", [
    ({"mode": 2}, "mode = 2: expected 0 (pump) or 1 (turbine)"),
    ({"mode": 0, "fallhead": -1.0}, "fallhead = -1 m: must be a finite number >= 0"),
])
def test_bad_parameters_fail_cleanly(fmu, start, message):
    messages = []
    with pytest.raises(Exception, match="failed with status 3") as info:
        fmpy.simulate_fmu(str(fmu), stop_time=0.01, output_interval=DT, start_values=start,
                          logger=lambda env, name, status, cat, msg: messages.append(msg))
    assert type(info.value).__name__ == "FMICallException"
    assert any(message in m.decode() for m in messages), messages


@needs_cc
def test_a_mode_outside_the_export_fails_at_set_time(bundle, tmp_path):
    path, _ = write_fmu(bundle, tmp_path / "pump.fmu", modes=("pump",))
    messages = []
    with pytest.raises(Exception, match="failed with status 3"):
        fmpy.simulate_fmu(str(path), stop_time=0.01, output_interval=DT,
                          start_values={"mode": 1},
                          logger=lambda env, name, status, cat, msg: messages.append(msg))
    assert any(b"mode = 1 (turbine): not in this FMU's bundle export" in m for m in messages)


# --------------------------------------------------------------------------------------------------
# Without a compiler; with rptcal's own FMI header
# --------------------------------------------------------------------------------------------------


def test_without_a_compiler_a_source_fmu_and_a_warning(bundle, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    path, warnings = write_fmu(bundle, tmp_path / "src.fmu")
    assert len(warnings) == 1 and "no C compiler found" in warnings[0]
    assert "source FMU without binaries" in warnings[0]
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "no C compiler found" in err
    names = zipfile.ZipFile(path).namelist()
    assert not any(n.startswith("binaries/") for n in names)
    assert {"sources/rptcal_fmu.c", "sources/rptcal_params.c", "sources/rptcal_emulator.h",
            "sources/rptcal_fmu_vars.h", "modelDescription.xml"} <= set(names)
    assert validate_fmu(str(path)) == []


@needs_cc
def test_the_fallback_header_builds_the_same_binary_behaviour(fmu, bundle, tmp_path, monkeypatch):
    monkeypatch.setattr("rptcal.codegen.fmu.fmi2_headers",
                        lambda: (host_build.HOST_HEADERS, "rptcal"))
    own, warnings = write_fmu(bundle, tmp_path / "own.fmu")
    assert warnings == []
    t = np.arange(301) * DT
    sig = np.zeros(t.size, dtype=[("time", float), ("omega1", float), ("omega2", float)])
    sig["time"], sig["omega1"], sig["omega2"] = t, 120.0 - 20.0 * t, 114.0
    kw = dict(start_time=0.0, stop_time=float(t[-1]), output_interval=DT, input=sig,
              output=["tau_set1", "tau_set2"])
    a, b = fmpy.simulate_fmu(str(fmu), **kw), fmpy.simulate_fmu(str(own), **kw)
    np.testing.assert_array_equal(a["tau_set1"], b["tau_set1"])
    assert np.ptp(a["tau_set1"]) > 1.0


@needs_cc
@pytest.mark.skipif(shutil.which("cmake") is None, reason="no cmake (FMPy builds FMUs with it)")
def test_fmpy_compiles_the_source_fmu_into_the_same_emulator(fmu, bundle, tmp_path):
    from fmpy.build import build_platform_binary

    src, warnings = write_fmu(bundle, tmp_path / "src.fmu", compiler="")
    assert "no host binary requested" in warnings[0]
    unzipped = tmp_path / "src"
    zipfile.ZipFile(src).extractall(unzipped)
    build_platform_binary(unzipped)             # FMPy's own build: CMake, <SourceFiles>, sources/
    t = np.arange(301) * DT
    sig = np.zeros(t.size, dtype=[("time", float), ("omega1", float), ("omega2", float)])
    sig["time"], sig["omega1"], sig["omega2"] = t, 120.0, 114.0 - 10.0 * t
    kw = dict(start_time=0.0, stop_time=float(t[-1]), output_interval=DT, input=sig,
              output=["tau_set1", "tau_set2"])
    a, b = fmpy.simulate_fmu(str(fmu), **kw), fmpy.simulate_fmu(str(unzipped), **kw)
    assert np.max(np.abs(a["tau_set2"] - b["tau_set2"])) <= TOL and np.ptp(a["tau_set2"]) > 0.1


def test_bad_output_names_and_options(bundle, tmp_path):
    with pytest.raises(InputError, match="must end in .fmu"):
        write_fmu(bundle, tmp_path / "x.zip", compiler="")
    existing = tmp_path / "e.fmu"
    existing.write_bytes(b"x")
    with pytest.raises(OutputExistsError):
        write_fmu(bundle, existing, compiler="")
    assert existing.read_bytes() == b"x"
    with pytest.raises(InputError, match="mode = 'turbine'"):
        write_fmu(bundle, tmp_path / "m.fmu", modes=("pump",), mode="turbine", compiler="")
    with pytest.raises(InputError, match="fallhead"):
        write_fmu(bundle, tmp_path / "f.fmu", fallhead=float("nan"), compiler="")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.fmu"]
