"""rptcal.tables: the Table2D lookup, table building from ζ lines, resampling of scattered sets.

Ground truth is the synthetic meanline RPT (rptcal.synth.meanline): tables built from its runs are
compared with the model itself, with tolerances derived from the linear-interpolation error bound
and second derivatives of the model estimated by finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rptcal.errors import BundleError, InputError
from rptcal.io.hdf5tree import Node
from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT
from rptcal.tables import (
    ModeTables,
    OperatingPoints,
    RunnerTables,
    Table2D,
    TableSet,
    auto_zeta_step,
    build_mode_tables,
    group_zeta_lines,
    nice_step,
)

MODEL = MeanlineRPT()
NAMES = ("Ch1", "Ch2", "eta1", "eta2")


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def lined_points(model, mode, zetas, n=15, seed=0, uniform=False):
    """Runs of the model on the ζ lines ``zetas``, λ1 inside the model's stability limits."""
    rng = np.random.default_rng(seed)
    lam1, zeta = [], []
    for z in zetas:
        lo, hi = model.stability_limits(mode, z)
        if uniform:
            lam = np.linspace(lo, hi, n)
        else:
            inner = np.sort(rng.uniform(lo, hi, n - 2))
            lam = np.concatenate([[lo], inner, [hi]])
        lam1.append(lam)
        zeta.append(np.full(n, z))
    lam1, zeta = np.concatenate(lam1), np.concatenate(zeta)
    c = model.coefficients(mode, lam1, zeta)
    return OperatingPoints(lambda1=lam1, lambda2=zeta * lam1, zeta=zeta, **c)


def scattered_points(model, mode, n, seed=0):
    """Runs of the model at random (λ1, ζ) inside its stability region."""
    rng = np.random.default_rng(seed)
    z0, z1 = ZETA_RANGE[mode]
    z = rng.uniform(z0, z1, n)
    lo, hi = model.stability_limits(mode, z)
    lam = lo + (hi - lo) * rng.uniform(0.0, 1.0, n)
    c = model.coefficients(mode, lam, z)
    return OperatingPoints(lambda1=lam, lambda2=z * lam, zeta=z, **c)


def barycentric(tri, xy, q):
    """Containing simplex and barycentric weights of points ``q`` in the triangulation ``tri``
    of ``xy`` (brute force over all triangles, independent of qhull's point location)."""
    a, b, c = (xy[tri.simplices[:, i]] for i in range(3))
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    px, py = q[:, 0][:, None], q[:, 1][:, None]
    w1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / det
    w2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    w0 = 1.0 - w1 - w2
    inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
    assert np.all(inside.any(axis=1)), "point outside the hull"
    s = np.argmax(inside, axis=1)
    rows = np.arange(q.shape[0])
    return s, np.column_stack([w0[rows, s], w1[rows, s], w2[rows, s]])


def model_value(model, mode, name, lam_i, zeta):
    """True value of ``name`` (Ch1…eta2) at runner i's own λ_i and ζ."""
    runner = int(name[-1])
    lam1 = lam_i if runner == 1 else lam_i / zeta
    return model.coefficients(mode, lam1, zeta)[name]


def d2_zeta_at_fixed_lambda(model, mode, name, lam_i, zeta, h=1e-4):
    """|∂²f/∂ζ²| at fixed λ_i (runner i's own axis), central finite difference."""
    f = [model_value(model, mode, name, lam_i, zeta + s * h) for s in (-1, 0, 1)]
    return np.abs(f[0] - 2 * f[1] + f[2]) / h**2


def d2_lambda_at_fixed_zeta(model, mode, name, lam_i, zeta, h=1e-4):
    """|∂²f/∂λ_i²| at fixed ζ, central finite difference."""
    f = [model_value(model, mode, name, lam_i + s * h, zeta) for s in (-1, 0, 1)]
    return np.abs(f[0] - 2 * f[1] + f[2]) / h**2


def hessian_norm(model, mode, name, lam1, zeta, h=1e-4):
    """Spectral norm of the Hessian of f(λ1, ζ) (finite differences)."""
    def f(a, b):
        return model.coefficients(mode, a, b)[name]
    fxx = (f(lam1 + h, zeta) - 2 * f(lam1, zeta) + f(lam1 - h, zeta)) / h**2
    fzz = (f(lam1, zeta + h) - 2 * f(lam1, zeta) + f(lam1, zeta - h)) / h**2
    fxz = (f(lam1 + h, zeta + h) - f(lam1 + h, zeta - h) - f(lam1 - h, zeta + h)
           + f(lam1 - h, zeta - h)) / (4 * h**2)
    mean, diff = 0.5 * (fxx + fzz), 0.5 * (fxx - fzz)
    return np.abs(mean) + np.sqrt(diff**2 + fxz**2)


# --------------------------------------------------------------------------------------------
# Table2D
# --------------------------------------------------------------------------------------------

def test_bilinear_hand_values():
    # f = 1 + 2λ + 10ζ + 4λζ is bilinear, so the table reproduces it exactly inside a cell
    lam = np.array([1.0, 2.0, 4.0])
    zeta = np.array([0.5, 1.0])
    values = 1 + 2 * lam[None, :] + 10 * zeta[:, None] + 4 * lam[None, :] * zeta[:, None]
    t = Table2D(lam, zeta, values)
    for a, b in [(1.5, 0.75), (3.0, 0.6), (1.0, 0.5), (4.0, 1.0), (2.0, 0.9)]:
        assert t(a, b) == pytest.approx(1 + 2 * a + 10 * b + 4 * a * b, rel=1e-14)
    # centre of a cell: mean of its four nodes (hand value)
    assert t(1.5, 0.75) == pytest.approx(np.mean(values[:, :2]), rel=1e-14)
    assert math.isnan(t(0.99, 0.7)) and math.isnan(t(2.0, 1.01)) and math.isnan(t(math.nan, 0.7))
    np.testing.assert_array_equal(t.lambda_min, [1.0, 1.0])
    np.testing.assert_array_equal(t.lambda_max, [4.0, 4.0])


def test_nan_between_lines_and_inside():
    # line 0 is defined on λ ∈ [1, 3], line 1 on [2, 4]
    lam = np.array([1.0, 2.0, 3.0, 4.0])
    zeta = np.array([0.8, 1.0])
    values = np.array([[1.0, 2.0, 3.0, np.nan], [np.nan, 5.0, 6.0, 7.0]])
    t = Table2D(lam, zeta, values)
    np.testing.assert_array_equal(t.lambda_min, [1.0, 2.0])
    np.testing.assert_array_equal(t.lambda_max, [3.0, 4.0])
    # between the lines, only the intersection [2, 3] of the two ranges is defined
    assert math.isnan(t(1.5, 0.9)) and not t.inside(1.5, 0.9)
    assert math.isnan(t(3.5, 0.9)) and not t.inside(3.5, 0.9)
    assert t(2.5, 0.9) == pytest.approx(0.5 * (2.5 + 5.5)) and t.inside(2.5, 0.9)
    # on a line only that line counts: the neighbour's NaN does not spread
    assert t(1.5, 0.8) == 1.5 and t.inside(1.5, 0.8)
    assert t(3.5, 1.0) == 6.5 and t.inside(3.5, 1.0)
    assert not t.inside(3.5, 0.8) and math.isnan(t(3.5, 0.8))
    # the interpolated limits (for information) enclose the usable range
    assert t.limits(0.9) == pytest.approx((1.5, 3.5))
    assert not t.inside(2.5, 0.79) and not t.inside(2.5, 1.01)
    lam_q = np.array([1.5, 3.5, 2.5, 1.5, 3.5, 3.5])
    zeta_q = np.array([0.9, 0.9, 0.9, 0.8, 1.0, 0.8])
    np.testing.assert_array_equal(t.inside_array(lam_q, zeta_q),
                                  [t.inside(a, b) for a, b in zip(lam_q, zeta_q, strict=True)])


def test_table2d_rejects_bad_breakpoints():
    with pytest.raises(InputError, match="strictly increasing"):
        Table2D([1.0, 1.0, 2.0], [0.8, 0.9], np.zeros((2, 3)))
    with pytest.raises(InputError, match="expected"):
        Table2D([1.0, 2.0], [0.8, 0.9], np.zeros((3, 2)))
    with pytest.raises(InputError, match="no finite value"):
        Table2D([1.0, 2.0], [0.8, 0.9], [[1.0, 2.0], [np.nan, np.nan]])


@st.composite
def tables(draw, allow_nan=False):
    nx = draw(st.integers(2, 7))
    nz = draw(st.integers(2, 5))
    steps = st.floats(0.01, 3.0)
    x0 = draw(st.floats(-5.0, 5.0))
    z0 = draw(st.floats(0.1, 2.0))
    x = x0 + np.cumsum([0.0] + [draw(steps) for _ in range(nx - 1)])
    z = z0 + np.cumsum([0.0] + [draw(steps) for _ in range(nz - 1)])
    vals = np.array([[draw(st.floats(-1e3, 1e3)) for _ in range(nx)] for _ in range(nz)])
    if allow_nan:
        mask = np.array([[draw(st.booleans()) for _ in range(nx)] for _ in range(nz)])
        mask[:, 0] = False  # keep one finite value per line (a line needs a λ range)
        vals = np.where(mask, np.nan, vals)
    assume_distinct = np.all(np.diff(x) > 0) and np.all(np.diff(z) > 0)
    if not assume_distinct:  # float rounding of x0 + tiny steps
        x = np.arange(nx, dtype=float)
        z = 1.0 + np.arange(nz, dtype=float)
    return x, z, vals


@settings(max_examples=150, deadline=None)
@given(data=tables(), u=st.floats(0.0, 1.0), t=st.floats(0.0, 1.0),
       cell=st.tuples(st.integers(0, 10), st.integers(0, 10)))
def test_lookup_never_extrapolates(data, u, t, cell):
    x, z, v = data
    tab = Table2D(x, z, v)
    k = cell[0] % (x.size - 1)
    j = cell[1] % (z.size - 1)
    lam = min(max(x[k] + u * (x[k + 1] - x[k]), x[k]), x[k + 1])
    zeta = min(max(z[j] + t * (z[j + 1] - z[j]), z[j]), z[j + 1])
    got = tab(lam, zeta)
    nodes = v[j:j + 2, k:k + 2]
    # a + u·(b − a) in floating point may step one rounding past the node range
    slack = 1e-12 * max(1.0, np.max(np.abs(nodes)))
    assert nodes.min() - slack <= got <= nodes.max() + slack


@settings(max_examples=100, deadline=None)
@given(data=tables(allow_nan=True))
def test_lookup_on_breakpoints_returns_nodes(data):
    x, z, v = data
    tab = Table2D(x, z, v, lambda_min=np.full(z.size, x[0]), lambda_max=np.full(z.size, x[-1]))
    for j in range(z.size):
        for k in range(x.size):
            got = tab(float(x[k]), float(z[j]))
            if np.isnan(v[j, k]):
                assert math.isnan(got)
            else:
                assert got == v[j, k]


@settings(max_examples=100, deadline=None)
@given(data=tables(allow_nan=True),
       pts=st.lists(st.tuples(st.floats(-10, 30), st.floats(0.0, 15.0)), min_size=1,
                    max_size=20))
def test_scalar_equals_vectorised(data, pts):
    x, z, v = data
    tab = Table2D(x, z, v)
    # add the breakpoints themselves, where the zero-weight branches matter
    lam = np.array([p[0] for p in pts] + list(x) + [x[-1]] * z.size)
    zeta = np.array([p[1] for p in pts] + [z[0]] * x.size + list(z))
    vec = tab.lookup(lam, zeta)
    scalar = np.array([tab(a, b) for a, b in zip(lam.tolist(), zeta.tolist(), strict=True)])
    np.testing.assert_array_equal(vec, scalar)  # bit-identical, NaN where NaN
    np.testing.assert_array_equal(tab.inside_array(lam, zeta),
                                  [tab.inside(a, b) for a, b in zip(lam, zeta, strict=True)])
    rt = RunnerTables(tab, Table2D(x, z, 2.0 * v))
    pairs = np.array([rt(a, b) for a, b in zip(lam.tolist(), zeta.tolist(), strict=True)])
    np.testing.assert_array_equal(pairs[:, 0], scalar)
    np.testing.assert_array_equal(pairs[:, 1], rt.eta.lookup(lam, zeta))


# --------------------------------------------------------------------------------------------
# grouping helpers
# --------------------------------------------------------------------------------------------

def test_group_zeta_lines_and_steps():
    z = np.array([0.8, 0.7, 0.701, 0.9, 0.799, 0.7])
    groups = group_zeta_lines(z, 0.005)
    assert [sorted(g.tolist()) for g in groups] == [[1, 2, 5], [0, 4], [3]]
    assert nice_step(0.023) == 0.02 and nice_step(0.03) == 0.025 and nice_step(0.5) == 0.5
    assert nice_step(7.0) == 5.0 and nice_step(1.0) == 1.0
    # 400 runs over ζ 0.7…1.1: spacing 0.4/20 = 0.02
    assert auto_zeta_step(np.linspace(0.7, 1.1, 400)) == 0.02


# --------------------------------------------------------------------------------------------
# tables from ζ lines
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_lines_reproduced_exactly_and_nan_outside(mode):
    zetas = np.round(np.arange(ZETA_RANGE[mode][0], ZETA_RANGE[mode][1] + 1e-9, 0.05), 10)
    pts = lined_points(MODEL, mode, zetas, n=12, seed=3)
    b = build_mode_tables(pts, mode=mode)
    assert not b.resampled and len(b.lines) == zetas.size
    rng = np.random.default_rng(4)
    for runner in (1, 2):
        rt = b.tables.runner(runner)
        np.testing.assert_allclose(rt.Ch.zeta, zetas, rtol=0, atol=1e-15)
        for j, z in enumerate(zetas):
            on = np.isclose(pts.zeta, z)
            lam_line = pts.lam(runner)[on]
            # the stability limits are the measured λ range of the line, exactly
            assert rt.Ch.lambda_min[j] == lam_line.min()
            assert rt.Ch.lambda_max[j] == lam_line.max()
            order = np.argsort(lam_line)
            for q in ("Ch", "eta"):
                meas = pts.value(runner, q)[on][order]
                # on the measured λ the table returns the measured values exactly
                got = rt[q].lookup(lam_line[order], z)
                np.testing.assert_array_equal(got, meas)
                # anywhere on the line: the piecewise-linear interpolant through the runs
                # (np.interp evaluates the same line with another formula: a few ulp)
                lam_q = rng.uniform(lam_line.min(), lam_line.max(), 200)
                np.testing.assert_allclose(rt[q].lookup(lam_q, z),
                                           np.interp(lam_q, lam_line[order], meas),
                                           rtol=1e-12, atol=1e-13)
                # NaN outside the line's measured range (where the grid extends further)
                outside = rt[q].lambda_[(rt[q].lambda_ < lam_line.min())
                                        | (rt[q].lambda_ > lam_line.max())]
                assert np.all(np.isnan(rt[q].lookup(outside, z)))
        assert b.fit_rmse[f"runner{runner}"]["Ch"] == 0.0
        assert b.fit_rmse[f"runner{runner}"]["eta"] == 0.0


def _line_bound(model, mode, name, b, lam_i, zeta):
    """Interpolation error bound of the lined table at (λ_i, ζ) (see the test below)."""
    runner = int(name[-1])
    tab = b.tables.runner(runner).Ch
    z = tab.zeta
    j = np.clip(np.searchsorted(z, zeta, side="right") - 1, 0, z.size - 2)
    t = (zeta - z[j]) / (z[j + 1] - z[j])
    total = np.zeros_like(lam_i)
    for jj, w in ((j, 1.0 - t), (j + 1, t)):
        # λ direction on line jj: |L − f| ≤ h²/8·|f_λλ| with h the bracketing measured spacing
        for idx in np.unique(jj):
            sel = jj == idx
            lam_line = np.sort(b.lines[idx].points.lam(runner))
            k = np.clip(np.searchsorted(lam_line, lam_i[sel]) - 1, 0, lam_line.size - 2)
            a, h = lam_line[k], lam_line[k + 1] - lam_line[k]
            # max |f_λλ| on [a, a + h] from 9 samples, × 1.25 for the maximum between samples
            # (C_h is a quadratic in λ at fixed ζ, so its f_λλ is constant; η = ratio of two
            # quadratics varies smoothly over one interval of ≈ 0.1 in λ)
            zj = np.full(sel.sum(), z[idx])
            fll = np.max([d2_lambda_at_fixed_zeta(model, mode, name, a + s * h, zj)
                          for s in np.linspace(0.0, 1.0, 9)], axis=0)
            total[sel] += w[sel] * h**2 / 8.0 * 1.25 * fll
    # ζ direction: |(1−t)f_j + t f_j+1 − f| ≤ Δζ²/8·max|f_ζζ| on [ζ_j, ζ_j+1] at fixed λ_i;
    # the max is taken over 9 samples of the interval, × 1.25 for the maximum between them
    dz = z[j + 1] - z[j]
    fzz = np.max([d2_zeta_at_fixed_lambda(model, mode, name, lam_i, z[j] + s * dz)
                  for s in np.linspace(0.0, 1.0, 9)], axis=0)
    return total + 1.25 * dz**2 / 8.0 * fzz + 1e-12


@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_between_lines_within_interpolation_bound(mode):
    zetas = np.round(np.arange(ZETA_RANGE[mode][0], ZETA_RANGE[mode][1] + 1e-9, 0.05), 10)
    pts = lined_points(MODEL, mode, zetas, n=15, seed=5)
    b = build_mode_tables(pts, mode=mode)
    rng = np.random.default_rng(6)
    for name in NAMES:
        runner, q = int(name[-1]), name[:-1]
        tab = b.tables.runner(runner)[q]
        zeta = rng.uniform(zetas[0], zetas[-1], 3000)
        lo = np.array([tab.limits(v)[0] for v in zeta])
        hi = np.array([tab.limits(v)[1] for v in zeta])
        lam = lo + (hi - lo) * rng.uniform(0, 1, zeta.size)
        keep = tab.inside_array(lam, zeta)
        lam, zeta = lam[keep], zeta[keep]
        assert lam.size > 1000
        err = np.abs(tab.lookup(lam, zeta) - model_value(MODEL, mode, name, lam, zeta))
        bound = _line_bound(MODEL, mode, name, b, lam, zeta)
        assert np.all(err <= bound), (name, np.max(err / bound))
        # the bound is not vacuous: the worst point uses a sizeable part of it
        assert np.max(err / bound) > 0.05


def test_duplicates_averaged_or_rejected():
    zetas = [0.8, 0.85, 0.9]
    pts = lined_points(MODEL, "turbine", zetas, n=6, seed=1, uniform=True)
    d = pts.as_dict()
    # repeat run 2 of the first line with C_h1 higher by 0.1 and λ1 within the 1e-6 tolerance
    extra = {k: np.append(v, v[2]) for k, v in d.items()}
    extra["Ch1"][-1] += 0.1
    extra["lambda1"][-1] *= 1 + 1e-8
    dup = OperatingPoints(**extra, labels=tuple(pts.labels) + ("copy of run 3",))
    b = build_mode_tables(dup, mode="turbine")
    assert b.duplicates == [("run 3", "copy of run 3")]
    t = b.tables.runner1.Ch
    assert t(float(pts.lambda1[2]), 0.8) == pytest.approx(pts.Ch1[2] + 0.05, rel=1e-6)
    # residuals ±0.05 on the two duplicates, 0 elsewhere: RMS = sqrt(2·0.05²/19)
    assert b.fit_rmse["runner1"]["Ch"] == pytest.approx(math.sqrt(2 * 0.05**2 / 19), rel=1e-4)
    assert b.tables.runner1.attrs["n_duplicates"] == 1
    with pytest.raises(InputError, match=r"run 3 and copy of run 3: duplicated operating point"):
        build_mode_tables(dup, mode="turbine", strict=True)


def _with(pts, **changes):
    d = pts.as_dict()
    d.update(changes)
    return OperatingPoints(**d, labels=pts.labels)


def test_line_errors_name_the_runs():
    pts = lined_points(MODEL, "pump", [0.8, 0.9, 1.0], n=5, seed=2)
    z = pts.zeta.copy()
    z[7] = 0.95                                   # a stray run between two lines
    with pytest.raises(InputError, match=r"run 8: speed ratio ζ = 0.95 is on no ζ line"):
        build_mode_tables(_with(pts, zeta=z), mode="pump")
    z = pts.zeta.copy()
    z[[7, 8]] = 0.95                              # a line of two runs
    with pytest.raises(InputError, match=r"line at ζ = 0.95 has only 2 runs \(run 8, run 9\)"):
        build_mode_tables(_with(pts, zeta=z), mode="pump")
    z = pts.zeta.copy()
    z[5:10] = 0.9 + np.arange(5) * 0.004          # one "line" chained over 0.016 > tol
    with pytest.raises(InputError, match=r"chain into one ζ line"):
        build_mode_tables(_with(pts, zeta=z), mode="pump")
    one = lined_points(MODEL, "pump", [0.9], n=5)
    with pytest.raises(InputError, match="at least 2 ζ lines"):
        build_mode_tables(one, mode="pump")
    lam = pts.lambda1.copy()
    lam[5:10] = lam[5]                            # a line of 5 runs at one operating point
    with pytest.raises(InputError, match="only 1 distinct operating points"):
        build_mode_tables(_with(pts, lambda1=lam, lambda2=lam * pts.zeta), mode="pump")


def test_scattered_not_resamplable():
    pts = scattered_points(MODEL, "pump", 12)
    lam = np.full(12, 3.0)
    with pytest.raises(InputError, match="neither on ζ lines nor resamplable"):
        build_mode_tables(_with(pts, lambda1=lam, lambda2=lam * pts.zeta), mode="pump")
    with pytest.raises(InputError, match="neither on ζ lines nor resamplable"):
        build_mode_tables(pts.subset([0, 1]), mode="pump")
    with pytest.raises(InputError, match="fewer than 2 lines"):
        build_mode_tables(pts, mode="pump", zeta_step=1.0)


# --------------------------------------------------------------------------------------------
# resampling a scattered set
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_scattered_set_resampled(mode):
    from scipy.spatial import ConvexHull, Delaunay

    pts = scattered_points(MODEL, mode, 380, seed=11)
    b = build_mode_tables(pts, mode=mode)
    assert b.resampled and b.zeta_step == auto_zeta_step(pts.zeta)
    z_lines = b.tables.runner1.Ch.zeta
    # lines at the multiples of the step inside the hull's ζ range
    np.testing.assert_allclose(z_lines / b.zeta_step, np.round(z_lines / b.zeta_step),
                               atol=1e-9)
    assert z_lines[0] - pts.zeta.min() < b.zeta_step and pts.zeta.max() - z_lines[-1] < b.zeta_step

    span_l, span_z = np.ptp(pts.lambda1), np.ptp(pts.zeta)

    def scaled(lam1, zeta):
        return np.column_stack([(lam1 - pts.lambda1.min()) / span_l,
                                (zeta - pts.zeta.min()) / span_z])

    xy = scaled(pts.lambda1, pts.zeta)
    tri = Delaunay(xy)
    hull = ConvexHull(np.column_stack([pts.lambda1, pts.zeta]))
    hv = np.column_stack([pts.lambda1, pts.zeta])[hull.vertices]
    for j, zl in enumerate(z_lines):
        # stability limits = the convex hull's λ1 range on the line (edges of an independent
        # ConvexHull intersected with ζ = zl)
        a, c = hv, np.roll(hv, -1, axis=0)
        cross = (np.minimum(a[:, 1], c[:, 1]) <= zl) & (np.maximum(a[:, 1], c[:, 1]) >= zl) \
            & (a[:, 1] != c[:, 1])
        w = (zl - a[cross, 1]) / (c[cross, 1] - a[cross, 1])
        lam_hull = a[cross, 0] + w * (c[cross, 0] - a[cross, 0])
        assert b.tables.runner1.Ch.lambda_min[j] == pytest.approx(lam_hull.min(), rel=1e-12)
        assert b.tables.runner1.Ch.lambda_max[j] == pytest.approx(lam_hull.max(), rel=1e-12)
        np.testing.assert_allclose(b.tables.runner2.Ch.lambda_min[j], zl * lam_hull.min(),
                                   rtol=1e-12)
        # along each line the table is the Delaunay interpolant (what LinearNDInterpolator
        # computes: barycentric weights in the containing triangle)
        lam_q = np.linspace(lam_hull.min(), lam_hull.max(), 101)[1:-1]
        simplex, weights = barycentric(tri, xy, scaled(lam_q, np.full_like(lam_q, zl)))
        for name in NAMES:
            ref = np.sum(getattr(pts, name)[tri.simplices[simplex]] * weights, axis=1)
            runner, q = int(name[-1]), name[:-1]
            lam_i = lam_q if runner == 1 else zl * lam_q
            np.testing.assert_allclose(b.tables.runner(runner)[q].lookup(lam_i, zl), ref,
                                       rtol=1e-11, atol=1e-12)

    # against the truth between the lines: |table − f| ≤ (1−t)·E_j + t·E_j+1 + Δζ²/8·|g''|,
    # with E = ½·M·h² the error of linear interpolation on a triangle (h the largest distance
    # from the point to the triangle's vertices, M the spectral norm of the Hessian of f in
    # (λ1, ζ), taken as 2 × its largest finite-difference value at the vertices and the point),
    # and g(ζ) = f at fixed λ_i between the lines.
    rng = np.random.default_rng(12)
    zq = rng.uniform(z_lines[0], z_lines[-1], 600)
    for name in NAMES:
        runner, q = int(name[-1]), name[:-1]
        tab = b.tables.runner(runner)[q]
        lim = np.array([tab.limits(v) for v in zq])
        lam_i = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.uniform(0, 1, zq.size)
        ok = tab.inside_array(lam_i, zq)
        lam_i, zeta = lam_i[ok], zq[ok]
        err = np.abs(tab.lookup(lam_i, zeta) - model_value(MODEL, mode, name, lam_i, zeta))
        j = np.clip(np.searchsorted(z_lines, zeta, side="right") - 1, 0, z_lines.size - 2)
        t = (zeta - z_lines[j]) / (z_lines[j + 1] - z_lines[j])
        bound = np.zeros_like(err)
        for jj, w in ((j, 1 - t), (j + 1, t)):
            zl = z_lines[jj]
            lam1 = lam_i if runner == 1 else lam_i / zl
            simplex, _ = barycentric(tri, xy, scaled(lam1, zl))
            verts = tri.simplices[simplex]
            vl, vz = pts.lambda1[verts], pts.zeta[verts]
            h2 = np.max((vl - lam1[:, None])**2 + (vz - zl[:, None])**2, axis=1)
            m = np.max([hessian_norm(MODEL, mode, name, vl[:, i], vz[:, i]) for i in range(3)]
                       + [hessian_norm(MODEL, mode, name, lam1, zl)], axis=0)
            bound += w * 0.5 * (2.0 * m) * h2
        dz = z_lines[j + 1] - z_lines[j]
        gzz = np.max([d2_zeta_at_fixed_lambda(MODEL, mode, name, lam_i, z_lines[j] + s * dz)
                      for s in (0.0, 0.5, 1.0)], axis=0)
        bound += 1.5 * dz**2 / 8.0 * gzz + 1e-12
        assert np.all(err <= bound), (name, np.max(err / bound))
        assert np.max(err / bound) > 0.01


# --------------------------------------------------------------------------------------------
# TableSet
# --------------------------------------------------------------------------------------------

def test_table_set_round_trip():
    builds = {m: build_mode_tables(lined_points(MODEL, m, [0.8, 0.85, 0.9], n=6), mode=m)
              for m in ("pump", "turbine")}
    ts = TableSet({m: b.tables for m, b in builds.items()})
    tree = ts.to_tree()
    assert sorted(tree) == [f"/tables/{m}/runner{i}" for m in ("pump", "turbine") for i in (1, 2)]
    back = TableSet.from_fragment_tree({**tree, "/rig/machine": Node(attrs={"rho": 998.0})})
    assert list(back) == ["pump", "turbine"]
    for m in ("pump", "turbine"):
        for r in (1, 2):
            for q in ("Ch", "eta"):
                a, c = ts.table(m, r, q), back.table(m, r, q)
                np.testing.assert_array_equal(a.values, c.values)
                assert a.same_grid(c)
        assert back[m].runner1.attrs["n_runs"] == 18
        assert isinstance(back[m], ModeTables)
    del tree["/tables/pump/runner2"]
    with pytest.raises(BundleError, match="/tables/pump/runner2 is missing"):
        TableSet.from_fragment_tree(tree, source="b.h5")
    tree["/tables/pump/runner2"] = Node(datasets={"lambda": np.arange(3.0)})
    with pytest.raises(BundleError, match="b.h5: /tables/pump/runner2 lacks the dataset"):
        TableSet.from_fragment_tree(tree, source="b.h5")
    with pytest.raises(BundleError, match="no /tables"):
        TableSet.from_fragment_tree({}, source="b.h5")


# --------------------------------------------------------------------------------------------
# the committed synthetic CFD set (datasets/cfd_runs.parquet) against its truth
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dataset_builds(datasets_dir, truth):
    """Tables of the committed CFD set, derived with the machine constants it was made with."""
    from rptcal.commands.build_tables import read_cfd_runs
    from rptcal.rig import Machine, Rig

    m = truth["cfd"]["machine"]
    rig = Rig(machine=Machine(runner_radius=m["R"], runner_area=m["A"], rho=m["rho"], g=m["g"]))
    runs = read_cfd_runs(datasets_dir / "cfd_runs.parquet", rig)
    model = MeanlineRPT.from_truth(truth["cfd"])
    builds = {mode: build_mode_tables(pts, mode=mode, n_excluded=n_ex)
              for mode, (pts, n_ex) in runs.items()}
    return model, builds


@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_dataset_lines_and_stability_limits(dataset_builds, truth, mode):
    model, builds = dataset_builds
    b = builds[mode]
    cfd = truth["cfd"]
    assert not b.resampled
    np.testing.assert_array_equal(b.tables.runner1.Ch.zeta, cfd["zeta_lines"][mode])
    unconverged = [r for r in cfd["unconverged_run_ids"] if r.startswith(mode[0].upper())]
    assert b.tables.runner1.attrs["n_excluded"] == len(unconverged)
    assert b.n_runs == len(cfd["zeta_lines"][mode]) * cfd["runs_per_line"][mode] - len(unconverged)
    assert not any(r in lab for lab in b.points.labels for r in unconverged)
    lim = cfd["stability_limits"][mode]
    for runner in (1, 2):
        t = b.tables.runner(runner).Ch
        for j, line in enumerate(b.lines):
            # stability limits = the line's measured λ range (converged runs)
            lam = line.points.lam(runner)
            assert t.lambda_min[j] == lam.min() and t.lambda_max[j] == lam.max()
        # … which the generator put at the model's limits: λ1 = R·ω1·A/Q round-trips through
        # Q to a few ulp (1e-13 relative)
        scale = 1.0 if runner == 1 else np.asarray(lim["zeta"])
        np.testing.assert_allclose(t.lambda_min, np.asarray(lim["lambda1_min"]) * scale,
                                   rtol=1e-13)
        np.testing.assert_allclose(t.lambda_max, np.asarray(lim["lambda1_max"]) * scale,
                                   rtol=1e-13)
        np.testing.assert_allclose(t.lambda_min, model.stability_limits(mode, t.zeta)[0] * scale,
                                   rtol=1e-13)


@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_dataset_tables_reproduce_truth(dataset_builds, mode):
    model, builds = dataset_builds
    b = builds[mode]
    rng = np.random.default_rng(21)
    for name in NAMES:
        runner, q = int(name[-1]), name[:-1]
        tab = b.tables.runner(runner)[q]
        # on the runs: the converged runs lie exactly on the model (to rounding of ω, Q, h, τ)
        pts = b.points
        zl = np.array([min(tab.zeta, key=lambda z: abs(z - v)) for v in pts.zeta])
        np.testing.assert_allclose(tab.lookup(pts.lam(runner), zl), pts.value(runner, q),
                                   rtol=0, atol=0)
        np.testing.assert_allclose(pts.value(runner, q),
                                   model_value(model, mode, name, pts.lam(runner), pts.zeta),
                                   rtol=1e-11)
        # between the lines: within the linear-interpolation bound (see _line_bound)
        zeta = rng.uniform(tab.zeta[0], tab.zeta[-1], 2000)
        lim = np.array([tab.limits(v) for v in zeta])
        lam = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.uniform(0, 1, zeta.size)
        keep = tab.inside_array(lam, zeta)
        lam, zeta = lam[keep], zeta[keep]
        assert lam.size > 1000
        err = np.abs(tab.lookup(lam, zeta) - model_value(model, mode, name, lam, zeta))
        bound = _line_bound(model, mode, name, b, lam, zeta)
        assert np.all(err <= bound), (name, np.max(err / bound))
        assert np.max(err / bound) > 0.05
