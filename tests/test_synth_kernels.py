"""The synthetic rig's simulation kernels give numpy's bits.

The simulation (:mod:`rptcal.synth.simulation`) replaced a numpy form with a kernel; seed 0's
files are byte-identical to the shipped ``datasets/`` only if every elementary function of the
kernel is numpy's to the bit (:mod:`rptcal.synth.kernel_math`) and the interpreted kernels
(``RPTCAL_JIT=0``) agree with the compiled ones.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rptcal.integrator import kernel, kernel_backend
from rptcal.synth import OUTPUT_FILES, generate
from rptcal.synth import kernel_math as km
from rptcal.synth.dtc_drive import DTC_FIELDS, DtcDrive, estimator_error_kernel
from rptcal.synth.rig_model import ReferenceRig

compiled = pytest.mark.skipif(kernel_backend() != "numba", reason="kernels run interpreted")


@kernel
def _apply(x, out, which):
    for i in range(x.size):
        if which == 0:
            out[i] = km.tanh(x[i])
        elif which == 1:
            out[i] = km.logaddexp0(x[i])
        else:
            out[i] = km.sqrt(x[i])


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


@pytest.fixture(scope="module")
def arguments() -> np.ndarray:
    rng = np.random.default_rng(0)
    bounds = np.array(km._TANH_BOUNDS)
    edges = np.concatenate([bounds, np.nextafter(bounds, 0.0), np.nextafter(bounds, np.inf)])
    return np.concatenate([rng.uniform(-30.0, 30.0, 200_000), rng.normal(0.0, 1.0, 200_000),
                           rng.normal(0.0, 1e-3, 20_000), rng.uniform(-3e3, 3e3, 20_000),
                           edges, -edges, [0.0, -0.0, 5e-324, 1e-300, 1e300, np.inf, -np.inf]])


@pytest.mark.parametrize("which, reference", [(0, np.tanh), (1, lambda x: np.logaddexp(0.0, x)),
                                              (2, lambda x: np.sqrt(np.abs(x)))])
def test_elementary_functions_are_numpys_to_the_bit(arguments, which, reference):
    x = np.abs(arguments) if which == 2 else arguments
    out = np.empty_like(x)
    _apply(x, out, which)
    bad = np.flatnonzero(_bits(out) != _bits(reference(x)))
    assert bad.size == 0, (x[bad[:5]], out[bad[:5]], reference(x)[bad[:5]])


def test_estimator_error_kernel_is_the_numpy_formula():
    rng = np.random.default_rng(1)
    tau, w = rng.uniform(-300.0, 300.0, 5000), rng.uniform(-200.0, 200.0, 5000)
    w[:50] = 0.0
    for drive in [tr.drive for tr in ReferenceRig.default().emulator] + [DtcDrive()]:
        p = np.array(drive.params)
        assert len(p) == len(DTC_FIELDS)
        one = np.array([estimator_error_kernel(float(a), float(b), p, 0)
                        for a, b in zip(tau, w, strict=True)])
        np.testing.assert_array_equal(_bits(one), _bits(drive.estimator_error(tau, w)))


_SHORT_RUNS = """
import hashlib, sys
import numpy as np
from rptcal.synth import ExperimentPlan, MeasurementModel, ReferenceRig, vary
from rptcal.synth.coastdowns import coastdown_logs
from rptcal.synth.simulation import simulate
rig = ReferenceRig.default()
plan, _, _ = vary(ExperimentPlan.quick(), MeasurementModel(), np.random.default_rng(3))
runs = [r for spec in coastdown_logs(rig, plan, 1e-3)[2:4] for r in spec.runs]
for r in runs:        # 0.4 s of each: speed control, release, DTC drive, Stribeck, drift
    for name in ("omega_ref", "pi_on", "setpoint_a", "setpoint_b", "enable_a"):
        setattr(r, name, getattr(r, name)[:400])
sim = simulate(runs, dt=1e-3, substeps=4, stop_width=rig.stop_width, torque_limit=235.0,
               feedback_noise=0.01, rng=np.random.default_rng(0))
digest = hashlib.sha256()
for a in (sim.theta, sim.omega, sim.torque_a, sim.torque_b, sim.command_a, sim.command_b):
    digest.update(np.ascontiguousarray(a).tobytes())
print(digest.hexdigest())
"""


@compiled
def test_interpreted_kernels_give_the_compiled_bits():
    def run(jit: str) -> str:
        env = {**os.environ, "RPTCAL_JIT": jit}
        res = subprocess.run([sys.executable, "-c", _SHORT_RUNS], capture_output=True, text=True,
                             env=env, timeout=600)
        assert res.returncode == 0, res.stderr
        return res.stdout.strip()

    assert run("0") == run("1")


@compiled
def test_seed_0_regenerates_the_shipped_datasets(tmp_path, datasets_dir):
    result = generate(tmp_path / "ds", seed=0)
    assert [Path(p).name for p in result["files"]] == list(OUTPUT_FILES)
    for name in OUTPUT_FILES:
        new, shipped = (tmp_path / "ds" / name).read_bytes(), (datasets_dir / name).read_bytes()
        assert hashlib.sha256(new).digest() == hashlib.sha256(shipped).digest(), name
