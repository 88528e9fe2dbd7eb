"""Four-quadrant tables (issue #16, item 2): build-tables, the bundle group, the checks, the figure.

Ground truth: the meanline RPT (rptcal.synth.meanline) in the normal zones of both modes and its
four-quadrant surrogate (``MeanlineRPT.four_quadrant``, ``four_quadrant_coefficients``) for the
runs outside them; an analytic characteristic (quadratic forms of the unit velocity direction
plus a cubic term) for the interpolation alone; the exact harmonic functions of the sphere for
the fill. CFD sets are generated here (runs on a jittered grid of directions, half of them given
in each mode's frame), with several seeds.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import rptcal.bundle as B
from rptcal import hydraulics
from rptcal.bundle.canonical import content_hash
from rptcal.bundle.schema import check_content
from rptcal.cli import app
from rptcal.commands.build_tables import build_tables, read_cfd_runs
from rptcal.console import recorded_warnings
from rptcal.errors import BundleError, InputError
from rptcal.four_quadrant import (
    ZONES,
    coefficients_from_ch_eta,
    direction,
    mirror_mode,
    zone_of,
)
from rptcal.io.fragment import read_fragment
from rptcal.io.hdf5tree import Node, read_tree
from rptcal.rig import Rig
from rptcal.synth.meanline import MeanlineRPT
from rptcal.tables import TableSet
from rptcal.tables.four_quadrant import FourQuadrant, FourQuadrantTable, table_problems
from rptcal.tables.four_quadrant_build import MAX_EDGE, build_four_quadrant, default_axes
from rptcal.tables.four_quadrant_runs import DirectionPoints, unit_vectors
from rptcal.tables.harmonic_fill import harmonic_fill

#: The tables fragment of the shipped CFD set written before issue 16 (tests/data/README.md).
BEFORE_16 = Path(__file__).parent / "data" / "tables_before_issue16.h5"
RIG = Rig()
M = RIG.machine
R, A, RHO, G = M.runner_radius, M.runner_area, M.rho, M.g
MODEL = MeanlineRPT(R=R, A=A, rho=RHO, g=G)
RUNNER = CliRunner()
ZETAS = {"pump": (0.70, 0.85, 1.00, 1.15), "turbine": (0.70, 0.85, 1.00)}


# --------------------------------------------------------------------------------------------
# CFD sets
# --------------------------------------------------------------------------------------------

def stable_frame(seed: int, n: int = 10) -> pd.DataFrame:
    """Runs of the meanline model on ζ lines inside its stability limits (dimensional)."""
    rng = np.random.default_rng(seed)
    rows = []
    for mode, zetas in ZETAS.items():
        for z in zetas:
            lo, hi = MODEL.stability_limits(mode, z)
            for lam in np.linspace(lo, hi, n):
                om1 = float(rng.uniform(100.0, 140.0))
                Q = float(hydraulics.flow_from_tip_speed_ratio(lam, om1, R, A))
                op = MODEL.operating_point(mode, om1, z * om1, Q)
                rows.append({"run_id": f"{mode[0].upper()}{len(rows) + 1:03d}", "mode": mode,
                             "omega1": om1, "omega2": z * om1, "Q": Q,
                             **{k: float(op[k]) for k in ("h1", "h2", "tau1", "tau2")}})
    return pd.DataFrame(rows)


def sphere_directions(rng, step: float = 7.5, jitter: float = 0.3):
    """Pump-frame directions on a jittered grid over the sphere (rows of x, ψ ≈ step/cos x apart)
    and one run at each pole [rad]."""
    xs, ps = [np.array([-90.0, 90.0])], [np.zeros(2)]
    for k in range(-int(90 / step) + 1, int(90 / step)):
        x0 = k * step
        n = max(6, int(round(360.0 / step * math.cos(math.radians(x0)))))
        p = -180.0 + 360.0 / n * (np.arange(n) + rng.uniform() + rng.uniform(-jitter, jitter, n))
        xs.append(x0 + rng.uniform(-jitter, jitter, n) * step)
        ps.append((p + 180.0) % 360.0 - 180.0)
    return np.radians(np.concatenate(xs)), np.radians(np.concatenate(ps))


def outside_patches(x, psi, margin: float = 0.03):
    """Pump-frame directions outside both modes' stability regions (widened by ``margin``)."""
    from rptcal.synth.four_quadrant import in_stability_region

    xt, pt, _, _ = mirror_mode(x, psi, 0.0, 0.0)
    return (~in_stability_region(MODEL, "pump", x, psi, margin=margin)
            & ~in_stability_region(MODEL, "turbine", xt, pt, margin=margin))


def runaway_cluster(rng):
    """Pump-frame directions of a jittered 5 × 5 grid (±3° in x, ±6° in ψ) around the
    turbine's free runaway, where a CFD campaign for load rejection puts its runs [rad]."""
    from rptcal.synth.four_quadrant import runaway_direction

    xr, pr = runaway_direction(MODEL)
    gx, gp = np.meshgrid(np.radians([-3.0, -1.5, 0.0, 1.5, 3.0]),
                         np.radians([-6.0, -3.0, 0.0, 3.0, 6.0]), indexing="ij")
    xt = xr + gx.ravel() + rng.uniform(-0.2, 0.2, 25) * math.radians(1.5)
    pt = pr + gp.ravel() + rng.uniform(-0.2, 0.2, 25) * math.radians(3.0)
    return mirror_mode(xt, pt, 0.0, 0.0)[:2]


def fq_frame(seed: int, skip_zone: tuple[str, str] | None = None) -> pd.DataFrame:
    """Four-quadrant runs of the surrogate outside both stability regions, half of them in each
    mode's frame; ``skip_zone`` (frame, zone) leaves one zone without runs."""
    rng = np.random.default_rng(1000 + seed)
    x, psi = sphere_directions(rng)
    cx, cp = runaway_cluster(rng)
    x, psi = np.concatenate([x, cx]), np.concatenate([psi, cp])
    keep = outside_patches(x, psi)
    if skip_zone is not None:
        frame, zone = skip_zone
        zx, zp = (x, psi) if frame == "pump" else mirror_mode(x, psi, 0.0, 0.0)[:2]
        keep &= zone_of(zx, zp) != zone
    x, psi = x[keep], psi[keep]
    n = x.size
    N = rng.uniform(10.0, 20.0, n)                    # velocity scale [m/s]
    pole = np.abs(np.abs(x) - 0.5 * math.pi) < 1e-12
    speed = np.where(pole, 0.0, N * np.cos(x) / R)
    w1, w2, Q = speed * np.cos(psi), speed * np.sin(psi), A * N * np.sin(x)
    turbine = rng.permutation(n) < n // 2
    sign = np.where(turbine, -1.0, 1.0)
    w1, w2, Q = sign * w1 + 0.0, sign * w2 + 0.0, sign * Q + 0.0
    cols = {k: np.empty(n) for k in ("h1", "h2", "tau1", "tau2")}
    for mode, sel in (("pump", ~turbine), ("turbine", turbine)):
        r = MODEL.four_quadrant(mode, w1[sel], w2[sel], Q[sel])
        s = -1.0 if mode == "pump" else 1.0            # the mode's normal torque direction
        for i in "12":
            cols["h" + i][sel] = r["h" + i]
            cols["tau" + i][sel] = s * r["tau_h" + i]
    mode = np.where(turbine, "turbine", "pump")
    return pd.DataFrame({"run_id": [f"{m[0].upper()}4Q-{k:03d}" for k, m in enumerate(mode)],
                         "mode": mode, "omega1": w1, "omega2": w2, "Q": Q, **cols,
                         "region": "four_quadrant"})


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def quiet_build(*args, **kw):
    recorded_warnings(clear=True)
    with contextlib.redirect_stderr(io.StringIO()):
        summary = build_tables(*args, rig=RIG, force=True, **kw)
    return summary, recorded_warnings(clear=True)


def tables_of(path: Path) -> TableSet:
    return B.layout.read_tables(read_fragment(path, kind="tables").groups)


def random_directions(n: int, seed: int):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return np.arcsin(v[:, 0]), np.arctan2(v[:, 2], v[:, 1])


@pytest.fixture(scope="module")
def four_q_sets(tmp_path_factory):
    """Two seeds of stable + four-quadrant runs (the pump frame's reverse-rotation zone left
    without runs in seed 0), built with build-tables."""
    d = tmp_path_factory.mktemp("fq")
    out = {}
    for seed in (0, 1):
        skip = ("pump", "reverse_rotation") if seed == 0 else None
        df = pd.concat([stable_frame(seed), fq_frame(seed, skip)], ignore_index=True)
        cfd = write_csv(df, d / f"cfd{seed}.csv")
        summary, warnings = quiet_build([cfd], output=d / f"t{seed}.h5")
        out[seed] = (tables_of(d / f"t{seed}.h5"), summary, warnings, df)
    return out


# --------------------------------------------------------------------------------------------
# the grid, the table object, the fill
# --------------------------------------------------------------------------------------------

def test_axes_span_are_mirror_symmetric_and_fine_over_the_stability_regions(four_q_sets):
    ts = four_q_sets[0][0]
    x, psi = default_axes({m: ts[m] for m in ts})
    assert x[0] == -0.5 * math.pi and x[-1] == 0.5 * math.pi and np.all(np.diff(x) > 0)
    assert psi[0] == pytest.approx(-math.pi, abs=1e-15) and psi[-1] == pytest.approx(math.pi)
    np.testing.assert_array_equal(x, -x[::-1])                     # x → −x maps nodes on nodes
    shifted = np.where(psi > 0, psi - math.pi, psi + math.pi)
    assert np.abs(psi[np.searchsorted(psi, shifted - 1e-12)] - shifted).max() < 1e-12
    # the stability regions (x 10…20°, ψ 35…49°) lie in the 0.25° × 0.5° band
    for lo, hi, axis, step in ((10.0, 19.6, x, 0.25), (35.0, 49.0, psi, 0.5)):
        a = np.degrees(axis)
        band = a[(a >= lo) & (a <= hi)]
        assert np.diff(band).max() <= step + 1e-9
    assert np.degrees(np.diff(x)).max() <= 3.0 + 1e-9
    # the table group of a bundle stays small: 4 tables × (2 float64 + 1 uint8) per node
    assert 4 * x.size * psi.size * 17 < 2.5e6


def test_table_checks_name_the_dataset():
    x = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 5)
    psi = np.linspace(-math.pi, math.pi, 7)
    wh = np.ones((7, 5))
    src = np.zeros((7, 5), dtype=np.uint8)
    assert table_problems(x, psi, wh, wh, src) == []
    bad = wh.copy()
    bad[3, 2] = np.nan
    assert table_problems(x, psi, bad, wh, src) == ["'WH'[3, 2] = nan is not finite"]
    bad = wh.copy()
    bad[0, 2] = 2.0
    assert "'WB': the periodic ends differ at x[2]" in table_problems(x, psi, wh, bad, src)[0]
    bad = wh.copy()
    bad[2, 0] = 2.0
    bad[-1, 0] = bad[0, 0]
    assert "the pole x = −π/2 is not constant" in table_problems(x, psi, bad, wh, src)[0]
    s2 = src.copy()
    s2[1, 1] = 2
    assert "'source'[1, 1] = 2 is not 0 (data) or 1" in table_problems(x, psi, wh, wh, s2)[0]
    assert "'x' spans" in table_problems(x * 0.9, psi, wh, wh, src)[0]
    assert "'psi' is not strictly increasing" in table_problems(x, psi[::-1], wh, wh, src)[0]
    with pytest.raises(InputError, match="four-quadrant table pump runner1: 'WH'"):
        FourQuadrantTable(x, psi, np.ones((5, 7)), wh, src, name="pump runner1")


def test_lookup_is_bilinear_by_hand_and_dimensional_is_affinity_scaled():
    x = np.radians([-90.0, 0.0, 30.0, 90.0])
    psi = np.radians([-180.0, 0.0, 90.0, 180.0])
    wh = np.zeros((4, 4))
    wh[1:3, 1:3] = [[1.0, 2.0], [3.0, 5.0]]
    wh[3] = wh[0]
    wb = -wh
    t = FourQuadrantTable(x, psi, wh, wb, np.zeros((4, 4), dtype=np.uint8))
    # (x, ψ) = (10°, 30°): u = 1/3 in [0, 30°], v = 1/3 in [0, 90°]
    a, b = 1.0 + (2.0 - 1.0) / 3.0, 3.0 + (5.0 - 3.0) / 3.0
    expect = a + (b - a) / 3.0
    got_h, got_b = t.lookup(math.radians(10.0), math.radians(30.0))
    assert got_h == pytest.approx(expect, rel=1e-14) and got_b == pytest.approx(-expect)
    # h = N²·WH/(2g), τ = ρAR·N²·WB, and doubling every velocity quadruples both
    Q, w1, w2 = 0.1, 50.0, 40.0
    h, tau = t.dimensional(Q, w1, w2, R=R, A=A, rho=RHO, g=G)
    xq, pq = direction(Q, w1, w2, R, A)
    wq, bq = t.lookup(xq, pq)
    n2 = (Q / A) ** 2 + R * R * (w1 * w1 + w2 * w2)
    assert h == pytest.approx(n2 * wq / (2 * G)) and tau == pytest.approx(RHO * A * R * n2 * bq)
    h2, tau2 = t.dimensional(2 * Q, 2 * w1, 2 * w2, R=R, A=A, rho=RHO, g=G)
    assert h2 == pytest.approx(4 * h) and tau2 == pytest.approx(4 * tau)
    assert t.dimensional(0.0, 0.0, 0.0, R=R, A=A, rho=RHO, g=G) == (0.0, 0.0)
    assert all(math.isnan(v) for v in t.lookup(math.nan, 0.3))


def _harmonic(X, P):
    """Harmonic on the sphere: Re and Im of (e^{y + iψ})^n with y the Mercator coordinate."""
    y = np.arctanh(np.clip(np.sin(X), -1 + 1e-15, 1 - 1e-15))
    return np.exp(y) * np.cos(P) + 0.5 * np.exp(-2 * y) * np.sin(2 * P) + y


@pytest.mark.parametrize("band", [(-40.0, 5.0), (10.0, 60.0)])
def test_harmonic_fill_reproduces_a_harmonic_function_to_second_order(band):
    errs = []
    for nx, npsi in ((61, 73), (121, 145)):
        x = np.linspace(-0.5 * math.pi, 0.5 * math.pi, nx)
        psi = np.linspace(-math.pi, math.pi, npsi)
        X, P = np.meshgrid(x, psi)
        f = _harmonic(X, P)
        free = (X > math.radians(band[0])) & (X < math.radians(band[1]))
        known = ~free
        known[:, [0, -1]] = False               # f is singular at the poles: leave them free
        g = harmonic_fill(x, psi, np.where(known, f, 0.0), known)
        assert np.array_equal(g[:-1][known[:-1]], f[:-1][known[:-1]])   # the data stay exact
        assert np.array_equal(g[-1], g[0])                              # … and ψ is periodic
        errs.append(np.abs(g - f)[free].max() / np.abs(f[free]).max())
    assert errs[0] < 2e-3 and errs[1] < errs[0] / 3.0               # O(h²): ratio ≈ 4


def test_harmonic_fill_is_periodic_constant_at_poles_and_bounded():
    x = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 31)
    psi = np.linspace(-math.pi, math.pi, 37)
    known = np.zeros((37, 31), dtype=bool)
    known[5, 10] = known[20, 25] = True
    vals = np.zeros((37, 31))
    vals[5, 10], vals[20, 25] = -1.0, 2.0
    g = harmonic_fill(x, psi, vals, known)
    np.testing.assert_array_equal(g[0], g[-1])
    assert np.ptp(g[:, 0]) == 0.0 and np.ptp(g[:, -1]) == 0.0
    assert g.min() >= -1.0 and g.max() <= 2.0 and g[5, 10] == -1.0 and g[20, 25] == 2.0


# --------------------------------------------------------------------------------------------
# accuracy against the truth
# --------------------------------------------------------------------------------------------

def _quadratic_truth(seed: int):
    """Smooth test characteristic on the sphere: per coefficient vᵀHv + 0.3·(a·v)³."""
    rng = np.random.default_rng(seed)
    Hs = [(lambda m: 0.5 * (m + m.T))(rng.normal(size=(3, 3))) for _ in range(4)]
    a = [rng.normal(size=3) for _ in range(4)]

    def f(x, psi):
        v = unit_vectors(x, psi)
        return np.column_stack([np.einsum("ni,ij,nj->n", v, H, v) + 0.3 * (v @ ak) ** 3
                                for H, ak in zip(Hs, a, strict=True)])
    return f


@pytest.mark.parametrize("seed", [3, 4])
def test_runs_alone_reproduce_an_analytic_characteristic(seed):
    """Delaunay on runs 7.5° apart: the error stays inside the linear-interpolation bound."""
    f = _quadratic_truth(seed)
    x, psi = sphere_directions(np.random.default_rng(seed))
    runs = DirectionPoints("pump", x, psi, f(x, psi))
    ax, ap = default_axes(None)
    b = build_four_quadrant("pump", {}, runs=DirectionPoints.concat("turbine", [runs]),
                            x=ax, psi=ap)
    assert b.four_quadrant.extrapolated_zones == () and b.extended_share == 0.0   # all covered
    for k, tab in enumerate((b.four_quadrant.runner1, b.four_quadrant.runner2)):
        for col, xp in ((0, -0.5 * math.pi), (-1, 0.5 * math.pi)):   # a run at each pole
            pole = f(np.array([xp]), np.zeros(1))[0]
            np.testing.assert_allclose(tab.WH[:, col], pole[k], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(tab.WB[:, col], pole[k + 2], rtol=1e-12, atol=1e-12)
    qx, qp = random_directions(20000, seed)
    truth = f(qx, qp)
    # second derivative along great circles, by finite differences at the query points
    h = 1e-3
    vq = unit_vectors(qx, qp)
    t = np.cross(vq, np.random.default_rng(0).normal(size=vq.shape))
    t /= np.linalg.norm(t, axis=1)[:, None]

    def at(v):
        return f(np.arcsin(np.clip(v[:, 0], -1, 1)), np.arctan2(v[:, 2], v[:, 1]))
    m2 = np.abs(at(vq * math.cos(h) + t * math.sin(h)) - 2 * truth
                + at(vq * math.cos(h) - t * math.sin(h))).max(axis=0) / h**2
    for k, tab in enumerate((b.four_quadrant.runner1, b.four_quadrant.runner2)):
        for q, got in ((k, tab.lookup(qx, qp)[0]), (k + 2, tab.lookup(qx, qp)[1])):
            err = np.abs(got - truth[:, q])
            # linear interpolation on triangles of edges ≤ d: |e| ≤ M2·d²/2 (the 7.5° jittered
            # grid has edges ≲ 11°; the grid's own bilinear error is (0.5…3°)² smaller);
            # measured: largest 0.23…0.37, RMS 0.06…0.08 of the bound (3 seeds)
            bound = 0.5 * m2[q] * math.radians(11.0) ** 2
            assert err.max() < bound, (q, err.max(), bound)
            assert np.sqrt(np.mean(err**2)) < 0.15 * bound


@pytest.mark.parametrize("seed", [0, 1])
def test_tables_reproduce_the_four_quadrant_surrogate(four_q_sets, seed):
    ts = four_q_sets[seed][0]
    qx, qp = random_directions(20000, 10 + seed)
    for mode in ("pump", "turbine"):
        fq = ts[mode].four_quadrant
        truth = MODEL.four_quadrant_coefficients(mode, qx, qp)
        for i in (1, 2):
            tab = fq.runner(i)
            ext = tab.extended(qx, qp)
            # seed 0: the zone without runs (1/8 of the sphere) and its borders; seed 1: none
            assert (0.10 < ext.mean() < 0.25) if seed == 0 else ext.mean() < 0.02
            for q, got in zip(("WH", "WB"), tab.lookup(qx, qp), strict=True):
                tr = truth[f"{q}{i}"]
                scale = np.percentile(np.abs(tr), 95)
                err = np.abs(got - tr) / scale
                # runs ≈ 7.5° apart, linear on spherical triangles: measured p95 0.6…0.8 %,
                # largest 1.3…2.4 % of the typical magnitude (3 seeds), with 2× room
                assert np.percentile(err[~ext], 95) < 0.015, (mode, i, q)
                assert err[~ext].max() < 0.05, (mode, i, q)


def test_runaway_of_the_tables_matches_the_surrogate(four_q_sets):
    from scipy.optimize import fsolve

    from rptcal.synth.four_quadrant import runaway_direction

    xr, pr = runaway_direction(MODEL)
    truth = MODEL.four_quadrant_coefficients("turbine", np.array([xr]), np.array([pr]))
    wh_t = float(truth["WH1"][0] + truth["WH2"][0])
    for seed in (0, 1):
        fq = four_q_sets[seed][0]["turbine"].four_quadrant

        def torques(v, fq=fq):
            return [fq.runner1.lookup(v[0], v[1])[1], fq.runner2.lookup(v[0], v[1])[1]]
        xs, ps = fsolve(torques, [xr + 0.03, pr - 0.03])
        # measured 0.02…0.04° (3 seeds; runs of a 1.5° × 3° cluster at the runaway)
        assert abs(math.degrees(xs - xr)) < 0.1 and abs(math.degrees(ps - pr)) < 0.1
        # free runaway at a net head H: N² = 2gH/(WH1 + WH2), ω_i = N·cos x·(cos ψ, sin ψ)/R
        wh_b = fq.runner1.lookup(xs, ps)[0] + fq.runner2.lookup(xs, ps)[0]
        for trig in (math.cos, math.sin):
            w_t = math.sqrt(2 * G * 10.0 / wh_t) * math.cos(xr) * trig(pr) / R
            w_b = math.sqrt(2 * G * 10.0 / wh_b) * math.cos(xs) * trig(ps) / R
            assert abs(w_b / w_t - 1.0) < 0.02          # the target; measured 0.5…1.3 %


def test_normal_zone_agrees_with_the_ch_eta_lookup_and_the_truth(datasets_dir, truth, tmp_path):
    """At the stability limits (and inside them) the 4Q lookup is the C_h/η lookup to within a
    fraction of what the C_h/η tables themselves miss of the truth."""
    model = MeanlineRPT.from_truth(truth["cfd"])
    df = pd.read_parquet(datasets_dir / "cfd_runs.parquet")
    if "region" in df.columns:
        df = df[df["region"] != "four_quadrant"]
    cfd = write_csv(df, tmp_path / "cfd.csv")
    quiet_build([cfd], output=tmp_path / "t.h5", four_quadrant=True)
    ts = tables_of(tmp_path / "t.h5")
    rng = np.random.default_rng(5)
    for mode in ("pump", "turbine"):
        mt = ts[mode]
        zl = mt.runner1.Ch.zeta
        z = rng.uniform(zl[0], zl[-1], 3000)
        j = np.clip(np.searchsorted(zl, z) - 1, 0, zl.size - 2)
        lo = np.maximum(mt.runner1.Ch.lambda_min[j], mt.runner1.Ch.lambda_min[j + 1])
        hi = np.minimum(mt.runner1.Ch.lambda_max[j], mt.runner1.Ch.lambda_max[j + 1])
        for where, lam1 in (("inside", rng.uniform(lo, hi)),
                            ("limits", np.where(rng.uniform(size=z.size) < 0.5,
                                                lo * (1 + 1e-9), hi * (1 - 1e-9)))):
            ok = mt.runner1.Ch.inside_array(lam1, z) & mt.runner2.Ch.inside_array(lam1 * z, z)
            c = model.coefficients(mode, lam1[ok], z[ok])
            for i, rt in ((1, mt.runner1), (2, mt.runner2)):
                lam = lam1[ok] * (1.0 if i == 1 else z[ok])
                qx, qp, wh, wb = coefficients_from_ch_eta(mode, lam, z[ok], rt.Ch.lookup(lam, z[ok]),
                                                          rt.eta.lookup(lam, z[ok]), i)
                _, _, th, tb = coefficients_from_ch_eta(mode, lam, z[ok], c[f"Ch{i}"],
                                                        c[f"eta{i}"], i)
                got = mt.four_quadrant.runner(i).lookup(qx, qp)
                for ref, tru, val in ((wh, th, got[0]), (wb, tb, got[1])):
                    scale = np.abs(ref).max()
                    vs_table = np.abs(val - ref).max() / scale
                    table_error = np.abs(ref - tru).max() / scale
                    # measured ≤ 1.1 % (pump runner 2, whose C_h/η table misses the truth by
                    # 3.7 % there) and ≤ 0.1 % elsewhere: the 0.25° × 0.5° grid
                    assert vs_table < 0.02, (mode, where, i, vs_table)
                    assert np.abs(val - tru).max() / scale < table_error + 0.02


def test_pump_and_turbine_tables_are_mirror_images(four_q_sets):
    for seed in (0, 1):
        ts = four_q_sets[seed][0]
        p, t = ts["pump"].four_quadrant, ts["turbine"].four_quadrant
        X, P = np.meshgrid(p.runner1.x, p.runner1.psi)
        mx, mp, _, _ = mirror_mode(X, P, 0.0, 0.0)
        for i in (1, 2):
            wh, wb = t.runner(i).lookup(mx, mp)
            scale = np.abs(p.runner(i).WH).max()
            assert np.abs(p.runner(i).WH - wh).max() < 1e-9 * scale
            assert np.abs(p.runner(i).WB + wb).max() < 1e-9 * scale
            # node by node: x → −x reverses the x axis, ψ → ψ ± π is a shift of the ψ nodes
            psi = p.runner1.psi
            jm = np.array([np.argmin(np.abs(psi - v)) for v in mp[:, 0]])
            np.testing.assert_array_equal(p.runner(i).source, t.runner(i).source[jm][:, ::-1])


# --------------------------------------------------------------------------------------------
# build-tables: warnings, the fragment, no four-quadrant runs
# --------------------------------------------------------------------------------------------

def test_warning_names_the_zone_without_runs(four_q_sets):
    _, summary, warnings, _ = four_q_sets[0]
    fqs = summary["four_quadrant"]
    assert fqs["pump"]["zone_shares"]["reverse_rotation"] > 0.9
    assert fqs["turbine"]["zone_shares"]["reverse_flow"] > 0.9     # the same zone, mirrored
    lines = [w for w in warnings if "zone reverse_rotation" in w and w.startswith("pump")]
    assert len(lines) == 1 and "of its directions extended" in lines[0]
    for mode in ("pump", "turbine"):
        for z in ZONES:
            if fqs[mode]["zone_shares"][z] > 0:
                assert sum(f"{mode} four-quadrant tables: zone {z} " in w for w in warnings) == 1
    assert not any("no four-quadrant CFD runs" in w for w in warnings)
    _, summary1, _, _ = four_q_sets[1]
    assert summary1["four_quadrant"]["pump"]["zone_shares"]["reverse_rotation"] < 0.2


def test_stable_runs_build_todays_tables_exactly(datasets_dir, tmp_path):
    """Without four-quadrant runs the C_h/η groups are those of the shipped bundle (built before
    issue 16) byte for byte, and no four-quadrant group is written; with --four-quadrant they are
    written besides, with a warning that says where they come from."""
    shipped = read_tree(BEFORE_16)
    df = pd.read_parquet(datasets_dir / "cfd_runs.parquet")
    if "region" in df.columns:
        df = df[df["region"] != "four_quadrant"]
    cfd = tmp_path / "cfd.parquet"
    df.reset_index(drop=True).to_parquet(cfd, index=False)

    def c_h_eta(tree):
        return {k: v for k, v in tree.items() if k.startswith("/tables/")
                and not k.endswith("/four_quadrant")}

    summary, warnings = quiet_build([cfd], output=tmp_path / "a.h5")
    frag = read_fragment(tmp_path / "a.h5", kind="tables")
    assert content_hash(c_h_eta(frag.groups)) == content_hash(c_h_eta(shipped))
    assert not any(k.endswith("four_quadrant") for k in frag.groups)
    assert "four_quadrant" not in summary and "four_quadrant" not in frag.options
    assert not any("four-quadrant" in w for w in warnings)
    summary, warnings = quiet_build([cfd], output=tmp_path / "b.h5", four_quadrant=True)
    frag = read_fragment(tmp_path / "b.h5", kind="tables")
    assert content_hash(c_h_eta(frag.groups)) == content_hash(c_h_eta(shipped))
    assert sum(k.endswith("/four_quadrant") for k in frag.groups) == 4
    for mode in ("pump", "turbine"):
        assert any(w.startswith(f"{mode}: no four-quadrant CFD runs") for w in warnings)
        assert summary["four_quadrant"][mode]["extended_share"] > 0.99
    # a set with four-quadrant runs keeps today's stable runs for read_cfd_runs
    runs = read_cfd_runs(write_csv(pd.concat([stable_frame(0), fq_frame(0)]), tmp_path / "m.csv"),
                         RIG)
    assert {m: len(p) for m, (p, _) in runs.items()} == {"pump": 40, "turbine": 30}


# --------------------------------------------------------------------------------------------
# bad input: one line, exit 1, no output
# --------------------------------------------------------------------------------------------

def _invoke(tmp_path: Path, df: pd.DataFrame):
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.to_toml())
    out = tmp_path / "bad.h5"
    res = RUNNER.invoke(app, ["build-tables", str(write_csv(df, tmp_path / "bad.csv")), "--rig",
                              str(rig), "-o", str(out)])
    assert res.exit_code == 1 and not out.exists()
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in res.stderr
    return lines[0]


def test_contradicting_runs_are_named(tmp_path):
    base = pd.concat([stable_frame(0, n=6), fq_frame(0).iloc[:40]], ignore_index=True)
    twin = base.iloc[[45]].copy()                       # the same direction at twice the speed
    for c in ("omega1", "omega2", "Q"):
        twin[c] *= 2.0
    for c in ("h1", "h2", "tau1", "tau2"):
        twin[c] *= 4.0
    twin["run_id"] = "TWIN"
    ok = pd.concat([base, twin], ignore_index=True)
    _, warnings = quiet_build([write_csv(ok, tmp_path / "ok.csv")], output=tmp_path / "ok.h5")
    assert any("at the same direction averaged: 1 group (" in w and "run_id TWIN" in w
               for w in warnings)                                    # consistent: averaged
    twin["h1"] *= 1.1
    msg = _invoke(tmp_path, pd.concat([base, twin], ignore_index=True))
    assert f"run_id {base.run_id[45]}" in msg and "run_id TWIN" in msg
    assert "contradict each other: WH1" in msg
    # the same direction seen from the other mode's frame (mirrored) contradicts it too
    # the same run given in the other mode's frame: flow and speeds reversed, the head and the
    # torque column (the torque in that mode's normal direction) unchanged — consistent …
    other = base.iloc[[45]].copy()
    other["mode"] = "turbine" if other["mode"].iloc[0] == "pump" else "pump"
    for c in ("omega1", "omega2", "Q"):
        other[c] *= -1.0
    other["run_id"] = "MIRROR"
    quiet_build([write_csv(pd.concat([base, other], ignore_index=True), tmp_path / "m.csv")],
                output=tmp_path / "m.h5")
    # … unless its torque differs
    other["tau1"] *= 1.5
    msg = _invoke(tmp_path, pd.concat([base, other], ignore_index=True))
    assert "run_id MIRROR" in msg and "WB1" in msg


def _bad_set():
    """42 stable runs, then four-quadrant runs; the rows of three reverse-flow runs."""
    df = pd.concat([stable_frame(0, n=6), fq_frame(0).iloc[:30]], ignore_index=True)
    df["region"] = df["region"].fillna("")
    rows = [int(i) for i in np.flatnonzero((df.Q < 0).to_numpy() & (df.region == "four_quadrant"))]
    return df, rows[:3]


@pytest.mark.parametrize("case", ["region", "stable", "inf", "standstill"])
def test_bad_four_quadrant_input_is_one_line(tmp_path, case):
    import re

    df, (a, b, c) = _bad_set()
    if case == "region":
        df.loc[3, "region"] = "reverse"
        expect = r"row 4 \(run_id P004\): unknown region 'reverse' \(expected stable or four_quadrant\)"
    elif case == "stable":
        df.loc[a, "region"] = "stable"
        expect = rf"row {a + 1} \(run_id \S+\): region 'stable' but Q = -.*outside the normal zone"
    elif case == "inf":
        df.loc[b, "h2"] = np.inf
        expect = rf"row {b + 1} \(run_id \S+\): column 'h2': not finite"
    else:
        df.loc[c, ["Q", "omega1", "omega2"]] = 0.0
        expect = (rf"row {c + 1} \(run_id \S+\): Q = omega1 = omega2 = 0: a run at standstill "
                  "has no direction")
    assert re.search(expect, _invoke(tmp_path, df))


def test_four_quadrant_runs_need_the_dimensional_columns(tmp_path):
    df = stable_frame(0, n=6)
    dl = df[["run_id", "mode"]].copy()
    dl["lambda1"] = hydraulics.tip_speed_ratio(df.omega1, df.Q, R, A)
    dl["lambda2"] = hydraulics.tip_speed_ratio(df.omega2, df.Q, R, A)
    dl["zeta"] = df.omega2 / df.omega1
    for i in "12":
        dl["Ch" + i] = hydraulics.head_coefficient(df["h" + i], df.Q, A, G)
        dl["eta" + i] = 0.8
    dl["region"] = ["four_quadrant" if k == 2 else "" for k in range(len(dl))]
    msg = _invoke(tmp_path, dl)
    assert "row 3 (run_id" in msg and "needs the dimensional columns" in msg


# --------------------------------------------------------------------------------------------
# the bundle: schema 1.1, reading, validate, inspect, diff; schema 1.0 still loads
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bundles(four_q_sets, tmp_path_factory, datasets_dir):
    d = tmp_path_factory.mktemp("bundles")
    rig = d / "rig.toml"
    rig.write_text(RIG.to_toml())
    frag = d / "t.h5"
    write_csv(four_q_sets[1][3], d / "cfd.csv")
    quiet_build([d / "cfd.csv"], output=frag)
    with contextlib.redirect_stderr(io.StringIO()):
        new = B.build([frag], rig, "fq", d / "out")        # incomplete: warns
        # a bundle of the tables rptcal wrote before issue 16: schema 1.0
        old = B.build([BEFORE_16], rig, "old", d / "old")
    recorded_warnings(clear=True)                          # … not into later tests' summaries
    return new.path, old.path, frag


def test_bundle_of_schema_1_1_round_trips_and_validates(bundles, four_q_sets):
    path, old, frag = bundles
    b = B.load(path)
    assert b.attrs["schema_version"] == "1.1"
    built = four_q_sets[1][0]
    for mode in ("pump", "turbine"):
        fq = b.tables[mode].four_quadrant
        assert isinstance(fq, FourQuadrant) and fq.mode == mode
        for i in (1, 2):
            for k in ("x", "psi", "WH", "WB", "source"):
                np.testing.assert_array_equal(getattr(fq.runner(i), k),
                                              getattr(built[mode].four_quadrant.runner(i), k))
            assert fq.runner(i).source.dtype == np.uint8
        assert fq.extrapolated_zones == built[mode].four_quadrant.extrapolated_zones
    v = B.validate(path)
    assert v["valid"] and v["hash_ok"], v["errors"]
    groups = B.inspect(path)["groups"]
    node = groups["/tables/pump/runner1/four_quadrant"]
    assert node["datasets"]["WH"]["shape"] == list(b.tables["pump"].four_quadrant.runner1.shape)
    assert node["parameters"]["units_x"] == "rad" and node["parameters"]["frame"] == "pump"
    # schema 1.0 (the shipped bundle) still loads, without four-quadrant tables
    ob = B.load(old)
    assert ob.attrs["schema_version"] == "1.0"
    assert all(ob.tables[m].four_quadrant is None for m in ob.tables)
    d = B.diff(old, path)
    assert {f"/tables/{m}/runner{i}/four_quadrant" for m in ("pump", "turbine")
            for i in (1, 2)} <= set(d["added"])


def _corrupt(tree, gp, change):
    t = {k: Node(dict(v.attrs), dict(v.datasets)) for k, v in tree.items()}
    change(t, gp)
    return check_content(t).errors


def test_validate_names_a_corrupt_four_quadrant_group(bundles):
    path, _, _ = bundles
    tree = read_tree(path)
    gp = "/tables/turbine/runner2/four_quadrant"
    assert check_content(tree).errors == []

    def setd(name, fn):
        def change(t, g):
            a = np.array(t[g].datasets[name], copy=True)
            t[g].datasets[name] = fn(a)
        return change

    def nan(a):
        a[5, 7] = np.nan
        return a

    def pole(a):
        a[9, -1] += 1.0
        return a

    def ends(a):
        a[0, 40] += 1.0
        return a

    def src(a):
        a[3, 3] = 2
        return a
    cases = [(setd("WB", nan), "'WB'[5, 7] = nan is not finite"),
             (setd("WH", pole), "the pole x = π/2 is not constant"),
             (setd("WH", ends), "the periodic ends differ at x[40]"),
             (setd("source", src), "'source'[3, 3] = 2 is not 0 (data) or 1"),
             (lambda t, g: t[g].attrs.update(frame="pump"), "attribute 'frame' = 'pump'"),
             (lambda t, g: t[g].attrs.update(extrapolated_zones=["sideways"]),
              "unknown zone(s) sideways"),
             (lambda t, g: t.pop(g), "/tables/turbine/runner2/four_quadrant: missing"),
             (lambda t, g: t["/"].attrs.update(schema_version="1.0"), "need schema 1.1")]
    for change, text in cases:
        errors = _corrupt(tree, gp, change)
        assert len(errors) == 1 and text in errors[0] and "four_quadrant" in errors[0], \
            (text, errors)
        assert gp in errors[0] or text == "need schema 1.1"
    with pytest.raises(BundleError,
                       match=r"runner2/four_quadrant is missing \(.*runner1/four_quadrant is present"):
        B.layout.read_tables({k: v for k, v in tree.items()
                              if k != "/tables/pump/runner2/four_quadrant"})


# --------------------------------------------------------------------------------------------
# the figure
# --------------------------------------------------------------------------------------------

def test_plot_four_quadrant_draws_the_tables_extension_zones_and_a_path():
    from matplotlib.figure import Figure

    from rptcal.report.figure_file import write_figure
    from rptcal.report.four_quadrant_plot import plot_four_quadrant, wrap_path

    f = _quadratic_truth(7)
    x, psi = sphere_directions(np.random.default_rng(7), step=15.0)
    keep = zone_of(x, psi) != "reverse_rotation"
    runs = DirectionPoints("pump", x[keep], psi[keep], f(x[keep], psi[keep]))
    ax, ap = np.radians(np.linspace(-90, 90, 61)), np.radians(np.linspace(-180, 180, 73))
    fq = build_four_quadrant("pump", {}, runs=runs, x=ax, psi=ap).four_quadrant
    assert "reverse_rotation" in fq.extrapolated_zones
    t = np.linspace(0.0, 1.0, 200)
    px, pp = direction(0.37 - 0.6 * t, 145.0 - 220.0 * t, 140.0 - 200.0 * t, R, A)
    fig = plot_four_quadrant(None, fq, "pump", path=(px, pp))
    assert isinstance(fig, Figure)
    panels = [a for a in fig.axes if a.get_title(loc="left").startswith("runner")]
    assert [a.get_title(loc="left") for a in panels] == ["runner 1: WH1", "runner 2: WH2",
                                                         "runner 1: WB1", "runner 2: WB2"]
    for a in panels:
        assert a.get_xlim() == (-90.0, 90.0) and a.get_ylim() == (-180.0, 180.0)
        assert len(a.collections) >= 3          # the map, the hatched extension, its border
        drawn = [ln for ln in a.lines if ln.get_label() == "operating point"]
        assert len(drawn) == 1 and np.nanmax(np.abs(np.diff(drawn[0].get_ydata()))) < 180.0
    assert "reverse rotation" in fig.get_suptitle()
    assert write_figure(fig, fmt="png")[:8] == b"\x89PNG\r\n\x1a\n"
    # into given axes, and the path broken where ψ wraps
    fig2 = Figure()
    axes = fig2.subplots(2, 2)
    assert plot_four_quadrant(axes, fq) is fig2
    wx, wp = wrap_path(np.zeros(3), np.radians([170.0, -170.0, -160.0]))
    assert np.isnan(wx[1]) and np.isnan(wp[1]) and wx.size == 4
    assert MAX_EDGE == pytest.approx(math.radians(20.0))
