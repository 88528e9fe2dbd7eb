"""The emulator drivetrain friction (IM + AF-PMSM, eq. 10 with α, β ≥ 0) is resolved in one place.

``fit-friction`` with both machines in one call and ``bundle build`` from one fragment per machine
both use :func:`rptcal.friction.drivetrain_friction`. Here the IM's friction is convex in ω and the
AF-PMSM is measured over the upper half of the speeds only: each machine's eq. (10) has α, β > 0,
but over the overlap of the two tables the least-squares fit of the drivetrain table has β < 0,
and both commands give the same fit constrained to α, β ≥ 0 (SPEC §5).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.friction import drivetrain_friction, fit_linear_friction
from rptcal.io.fragment import read_fragment
from rptcal.io.hdf5tree import read_tree

QUANTUM = 2 * np.pi / (4096 * 1e-3)
LEVELS_IM = np.arange(10.0, 101.0, 10.0)
LEVELS_PMSM = np.arange(50.0, 101.0, 10.0)


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def encoder(w, dt=1e-3):
    counts = np.floor((np.cumsum(w) * dt + 0.2) * 4096 / (2 * np.pi))
    return np.diff(counts, prepend=counts[0] - w[0] * dt * 4096 / (2 * np.pi)) * QUANTUM


def staircase(path, levels, friction, *, hold=2.5, ramp=0.4, J=0.5, dt=1e-3, seed=0):
    """A friction staircase of one machine: speed plateaus at ``levels``, τ = τ_f(ω) + J·dω/dt."""
    rng = np.random.default_rng(seed)
    parts, w_now = [], 0.0
    for level in levels:
        x = np.arange(int(ramp / dt)) / int(ramp / dt)
        parts += [w_now + (level - w_now) * 0.5 * (1 - np.cos(np.pi * x)),
                  np.full(int(hold / dt), level)]
        w_now = level
    w = np.concatenate(parts)
    tau = friction(w) + J * np.gradient(w, dt) + rng.normal(0, 0.05, w.size)
    pd.DataFrame({"t": np.arange(w.size) * dt, "omega1": encoder(w), "tau1": tau}).to_parquet(
        path, index=False)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("drivetrain")
    return (tmp, staircase(tmp / "im.parquet", LEVELS_IM, lambda w: 1.0 + 3e-4 * w * w, seed=1),
            staircase(tmp / "pmsm.parquet", LEVELS_PMSM, lambda w: 0.1 + 5e-3 * w, seed=2))


def test_same_constrained_fit_through_fit_friction_and_bundle_build(logs, datasets_dir):
    tmp, im, pm = logs
    both, f_im, f_pm = tmp / "both.h5", tmp / "im.h5", tmp / "pmsm.h5"
    res = run("fit-friction", im, pm, "--setup", "emulator", "--component", "im",
              "--component", "pmsm", "-o", both)
    assert res.exit_code == 0, res.stderr
    assert "constrained to alpha, beta >= 0" in res.stderr
    for log, comp, out in ((im, "im", f_im), (pm, "pmsm", f_pm)):
        r = run("fit-friction", log, "--setup", "emulator", "--component", comp, "-o", out)
        assert r.exit_code == 0, r.stderr
    res = run("bundle", "build", f_im, f_pm, "--rig", datasets_dir / "rig.toml", "--name", "dt",
              "-o", tmp / "bundles")
    assert res.exit_code == 0, res.stderr
    assert "constrained to alpha, beta >= 0" in res.stderr

    frag = read_fragment(both).group("/friction/emulator/runner1")
    bundle = read_tree(tmp / "bundles" / "dt-v0001.h5")["/friction/emulator/runner1"]
    # the case is the one intended: each machine's fit is positive, the drivetrain's least-squares
    # β over the overlap of the tables is not
    for c in ("im", "pmsm"):
        assert frag.attrs[f"alpha_{c}"] > 0.0 and frag.attrs[f"beta_{c}"] > 0.0
    w, t = frag.datasets["omega"], frag.datasets["tau"]
    lo = max(frag.datasets["omega_im"][0], frag.datasets["omega_pmsm"][0])
    hi = min(frag.datasets["omega_im"][-1], frag.datasets["omega_pmsm"][-1])
    sel = (w >= lo) & (w <= hi)
    assert fit_linear_friction(w[sel], t[sel]).beta < 0.0
    # one function, one answer: α, β ≥ 0 and the same through both commands
    assert frag.attrs["alpha"] > 0.0 and frag.attrs["beta"] == 0.0
    for key in ("alpha", "beta", "rmse", "fit_offset"):
        assert bundle.attrs[key] == frag.attrs[key], key
    np.testing.assert_array_equal(bundle.datasets["omega"], w)
    np.testing.assert_array_equal(bundle.datasets["tau"], t)
    # and the same as the function itself on the fragment's machine tables
    fit = drivetrain_friction(frag.datasets["omega_im"], frag.datasets["tau_im"],
                              frag.datasets["omega_pmsm"], frag.datasets["tau_pmsm"]).fit
    assert fit.constrained and (fit.alpha, fit.beta) == (frag.attrs["alpha"], frag.attrs["beta"])
    # α of the constrained fit (β = 0, one direction, no offset): least squares through the origin
    ws, ts = w[sel], t[sel]
    assert fit.alpha == pytest.approx(float(ws @ ts / (ws @ ws)), rel=1e-12)


def test_table_only_needs_no_overlap():
    # identify-inertia needs the table only: machines measured over disjoint speeds still sum
    res = drivetrain_friction([1.0, 2.0], [1.0, 1.0], [10.0, 20.0], [2.0, 3.0], fit=False)
    assert res.fit is None
    np.testing.assert_allclose(res.table(np.array([1.0, 15.0])), [1.0 + 1.1, 1.0 + 2.5])
