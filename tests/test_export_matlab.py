"""Issue #17 item 4: the ``*_init.m`` of a ``.mat`` export and the labelled HDF5 tables.

(a) ``bundle export --format mat`` writes ``X_init.m`` beside ``X.mat``; the script references only
what the ``.mat`` holds (read with scipy), with the sizes of the bundle's datasets, and — where GNU
Octave is installed — its objects, interpolated as a Simulink n-D Lookup Table block with the
script's ``InterpMethod``/``ExtrapMethod``/``Odd`` would, give the runtime's kernels' values
(``runner_coefficients``, ``usable_range``, ``four_quadrant_lookup``, ``friction_table_torque``,
``calibrated_setpoint`` on the emulator's own parameter buffer) and ``Table2D`` within 1e-12.
(b) the bundle's tables carry HDF5 dimension scales and ``units``; the content hash, validation,
diff and loading are unchanged, labels that differ from the layout's are refused.
"""

from __future__ import annotations

import importlib
import math
import re
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
from test_runtime_helpers import truth_bundle
from typer.testing import CliRunner

import rptcal.bundle as B
from rptcal.bundle.canonical import content_hash
from rptcal.bundle.layout import labels
from rptcal.bundle.simulink_tables import usable_limits
from rptcal.cli import app
from rptcal.errors import OutputExistsError
from rptcal.io.hdf5tree import read_tree
from rptcal.runtime.correction import calibrated_setpoint, friction_table_torque
from rptcal.runtime.emulator import Emulator
from rptcal.runtime.lookup import Pack
from rptcal.runtime.rpt import (
    R_AREA,
    R_FQ1,
    R_G,
    R_RADIUS,
    R_RHO,
    R_TAB1,
    RPT_BASE,
    pack_runner_table,
    runner_coefficients,
    usable_range,
)
from rptcal.runtime.rpt4q import four_quadrant_lookup
from rptcal.runtime.step import (
    E_RUNNER,
    EMU_BASE,
    ER_ALPHA,
    ER_BETA,
    ER_DTC,
    ER_FB,
    ER_FI,
    ER_JA,
    ER_JB,
    ER_SIZE,
)
from rptcal.tables import RunnerTables, Table2D

build_mod = importlib.import_module("rptcal.bundle.build")
OCTAVE = shutil.which("octave-cli") or shutil.which("octave")
MODES = ("pump", "turbine")
runner = CliRunner()


# --- fixtures ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def frags(tmp_path_factory, truth, datasets_dir):
    """Fragments of a complete bundle with four-quadrant tables: tables from the shipped CFD set,
    the rest the synthetic rig's truth (friction and DTC maps measured at ω ≥ 0: odd tables)."""
    from rptcal.commands.build_tables import build_tables

    tmp = tmp_path_factory.mktemp("mat-bundle")
    truth_bundle(tmp / "truth", truth, reference="airgap")
    build_tables([datasets_dir / "cfd_runs.parquet"], rig=tmp / "truth" / "rig.toml",
                 output=tmp / "tables4q.h5")
    return tmp, [tmp / "tables4q.h5"] + [tmp / "truth" / n for n in
                                         ("fh.h5", "fe.h5", "inertia.h5", "dtc.h5")]


@pytest.fixture(scope="module")
def bundle_path(frags):
    tmp, paths = frags
    return build_mod.build(paths, tmp / "truth" / "rig.toml", "mexport", tmp / "plain",
                           require_complete=True, labels=False).path


@pytest.fixture(scope="module")
def exported(bundle_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("mat-export") / "rig-v0001.mat"
    B.export(bundle_path, out)
    return out, out.with_name("rig_v0001_init.m")


@pytest.fixture(scope="module")
def labelled(frags):
    tmp, paths = frags
    return build_mod.build(paths, tmp / "truth" / "rig.toml", "mexport", tmp / "labelled",
                           require_complete=True, labels=True).path


@pytest.fixture
def loader_with_labels(monkeypatch):
    """The loader with the label-aware check of foreign objects (the loader's own check now:
    kept so that these tests state what they rely on)."""
    monkeypatch.setattr(B, "_foreign_objects", labels.foreign_objects)


# --- (a) the init script and the .mat --------------------------------------------------------------

def _mat_get(m: dict, path: str):
    """A field of ``scipy.io.loadmat(..., struct_as_record=False)`` by its dotted path."""
    parts = path.split(".")
    node = m[parts[0]]
    for part in parts[1:]:
        if isinstance(node, np.ndarray) and node.dtype == object and node.size == 1:
            node = node.reshape(-1)[0]
        node = getattr(node, part)
    return node


def _script_sizes(text: str) -> dict[str, tuple[int, ...] | None]:
    sizes: dict[str, tuple[int, ...] | None] = {}
    for ref, dims in re.findall(r"assert\(isequal\(size\(rptcal_data\.([\w.]+)\), \[([\d ]+)\]",
                                text):
        sizes[ref] = tuple(int(n) for n in dims.split())
    for ref in re.findall(r"assert\(ischar\(rptcal_data\.([\w.]+)\)", text):
        sizes[ref] = None
    return sizes


def _objects(text: str) -> dict[str, dict]:
    """Per lookup-table object of the script: its table and breakpoint references, units and
    block settings."""
    out: dict[str, dict] = {}
    for name, cls in re.findall(r"if rptcal_simulink, (\w+) = Simulink\.(LookupTable|Breakpoint);",
                                text):
        out[name] = {"class": cls, "bp": {}, "bp_unit": {}}
    for name, k, field, value in re.findall(
            r"^(\w+)\.Breakpoints\((\d)\)\.(Value|Unit) = (.+);$", text, re.M):
        key = "bp" if field == "Value" else "bp_unit"
        out[name][key][int(k)] = value
    for name, field, value in re.findall(r"^(\w+)\.Table\.(Value|Unit) = (.+);$", text, re.M):
        out[name]["table" if field == "Value" else "unit"] = value
    for name, interp, extrap, odd in re.findall(
            r"^rptcal_lookup\.(\w+) = struct\('InterpMethod', '([^']*)', 'ExtrapMethod', "
            r"'(\w+)', 'Odd', (true|false)", text, re.M):
        out[name].update(interp=interp, extrap=extrap, odd=odd == "true")
    return out


def test_script_references_only_what_the_mat_holds(exported, bundle_path):
    mat, script = exported
    text = script.read_text(encoding="ascii")
    m = scipy.io.loadmat(mat, struct_as_record=False, squeeze_me=False)
    refs = set(re.findall(r"rptcal_data\.([A-Za-z]\w*(?:\.[A-Za-z]\w*)*)", text))
    sizes = _script_sizes(text)
    refs -= {"bundle.content_sha256", "bundle"}      # the hash check and rptcal_bundle
    assert refs and refs == set(sizes)           # every array the script uses has its size check
    for ref in sorted(refs):
        value = _mat_get(m, ref)
        if sizes[ref] is None:
            assert value.dtype.kind == "U", ref
        else:
            assert value.shape == sizes[ref], ref
    assert _mat_get(m, "bundle.content_sha256")[0] == read_tree(bundle_path)["/"].attrs[
        "content_sha256"]


def test_script_objects_match_the_bundle(exported, bundle_path):
    _, script = exported
    text = script.read_text(encoding="ascii")
    objs = _objects(text)
    tree = read_tree(bundle_path)
    tables = {n: o for n, o in objs.items() if o["class"] == "LookupTable"}
    expected = {f"{q}_{mode}_runner{r}" for q in ("Ch", "eta", "lambda_min", "lambda_max", "WH",
                                                   "WB") for mode in MODES for r in (1, 2)}
    expected |= {f"tau_{t}_runner{r}" for t in ("f", "f_im", "f_pmsm", "fb") for r in (1, 2)}
    expected |= {"dtc_runner1", "dtc_runner2"}
    assert set(tables) == expected
    ref = "rptcal_data."
    for mode in MODES:
        for r in (1, 2):
            gp = f"/tables/{mode}/runner{r}"
            ch = tables[f"Ch_{mode}_runner{r}"]
            assert ch["table"] == f"{ref}tables.{mode}.runner{r}.Ch_filled"
            assert ch["bp"] == {1: f"{ref}tables.{mode}.runner{r}.zeta",
                                2: f"{ref}tables.{mode}.runner{r}.lambda"}
            assert (ch["extrap"], ch["odd"], ch["unit"]) == ("Clip", False, "'1'")
            assert ch["interp"] == "Linear point-slope"
            wh = tables[f"WH_{mode}_runner{r}"]
            assert wh["bp"] == {1: f"{ref}tables.{mode}.runner{r}.four_quadrant.psi",
                                2: f"{ref}tables.{mode}.runner{r}.four_quadrant.x"}
            assert wh["bp_unit"] == {1: "'rad'", 2: "'rad'"} and wh["extrap"] == "Clip"
            assert tree[gp + "/four_quadrant"].datasets["WH"].shape == (
                tree[gp + "/four_quadrant"].datasets["psi"].size,
                tree[gp + "/four_quadrant"].datasets["x"].size)
    for r in (1, 2):
        d = tables[f"dtc_runner{r}"]
        assert d["table"] == f"{ref}dtc.runner{r}.tau_setpoint"
        assert d["bp"] == {1: f"{ref}dtc.runner{r}.tau_target", 2: f"{ref}dtc.runner{r}.omega"}
        assert (d["extrap"], d["unit"], d["bp_unit"]) == ("Linear", "'N*m'",
                                                          {1: "'N*m'", 2: "'rad/s'"})
        # the truth's DTC map was measured at ω ≥ 0 only: mirrored for reverse rotation
        assert tree[f"/dtc/runner{r}"].datasets["omega"].min() >= 0 and d["odd"]
        f = tables[f"tau_fb_runner{r}"]
        assert f["bp"] == {1: f"{ref}friction.emulator.runner{r}.omega_fb"}
        assert (f["extrap"], f["unit"], f["odd"]) == ("Linear", "'N*m'", True)
    assert re.search(r"rptcal_params\.runner1\.J_a = struct\('Value', rptcal_data\.inertia\."
                     r"hydraulic\.runner1\.J, 'Unit', 'kg\*m\^2'", text)
    assert re.search(r"rptcal_params\.torque_max = struct\('Value', rptcal_data\.rig\.limits\."
                     r"torque_max, 'Unit', 'N\*m'", text)
    assert text.isascii()


def test_usable_limits_by_hand():
    # lines 0 [1, 4] and 1 [2, 6] overlap in [2, 4]: two breakpoints one step inside (0, 1)
    # carry it; lines 1 [2, 6] and 2 [6.5, 7] do not overlap: the runtime blends them linearly
    zeta = np.array([0.0, 1.0, 2.0])
    lo, hi = np.array([1.0, 2.0, 6.5]), np.array([4.0, 6.0, 7.0])
    bp, tlo, thi = usable_limits(zeta, lo, hi)
    np.testing.assert_array_equal(bp, [0.0, 5e-324, np.nextafter(1.0, 0.0), 1.0, 2.0])
    np.testing.assert_array_equal(tlo, [1.0, 2.0, 2.0, 2.0, 6.5])
    np.testing.assert_array_equal(thi, [4.0, 4.0, 4.0, 6.0, 7.0])
    # against the runtime's usable range on a packed table, with np.interp (linear, clipped)
    lam = np.linspace(0.5, 7.5, 15)
    values = np.where((lam >= lo[:, None]) & (lam <= hi[:, None]), 1.0, np.nan)
    t = Table2D(lam, zeta, values, lo, hi)
    pack = Pack(1)
    ot = pack_runner_table(pack, RunnerTables(t, t))
    P = pack.buffer()
    rng = np.random.default_rng(3)
    for z in [-1.0, 0.0, 5e-324, 0.5, 1.0, 1.5, 2.0, 3.0, *rng.uniform(-0.5, 2.5, 50)]:
        r_lo, r_hi, *_ = usable_range(P, ot, float(z))
        assert np.interp(z, bp, tlo) == pytest.approx(r_lo, abs=1e-12), z
        assert np.interp(z, bp, thi) == pytest.approx(r_hi, abs=1e-12), z


def test_export_refuses_an_existing_script(exported, bundle_path, tmp_path):
    mat, script = exported
    out = tmp_path / "rig-v0001.mat"
    shutil.copy(script, tmp_path / script.name)
    before = (tmp_path / script.name).read_bytes()
    with pytest.raises(OutputExistsError, match=r"rig_v0001_init\.m: output exists"):
        B.export(bundle_path, out)
    assert not out.exists() and (tmp_path / script.name).read_bytes() == before
    res = runner.invoke(app, ["bundle", "export", str(bundle_path), "--format", "mat", "-o",
                              str(out)])
    assert res.exit_code == 1
    assert res.stderr.strip().splitlines() == [
        f"error: {tmp_path / script.name}: output exists (use --force to overwrite)"]
    res = runner.invoke(app, ["bundle", "export", str(bundle_path), "--format", "mat", "-o",
                              str(out), "--force"])
    assert res.exit_code == 0, res.stderr
    assert (tmp_path / script.name).read_text() == script.read_text().replace(
        str(mat.name), str(out.name))


# --- (a) GNU Octave: the objects interpolate like the runtime ---------------------------------------

_OCTAVE_LUT = r"""function y = rpt_lut(lut, m, q)
% A Simulink n-D Lookup Table block with InterpMethod 'Linear point-slope', the object's
% breakpoints and table, m.ExtrapMethod ('Clip' or 'Linear') and the mirroring m.Odd, at the
% query points q (one row each).
  nd = numel(lut.Breakpoints);
  s = ones(size(q, 1), 1);
  if m.Odd
    neg = q(:, end) < 0;
    q(neg, :) = -q(neg, :);
    s(neg) = -1;
    if nd == 1
      s(q(:, end) == 0) = 0;
    end
  end
  T = lut.Table.Value;
  b1 = lut.Breakpoints(1).Value(:);
  if nd == 1
    if strcmp(m.ExtrapMethod, 'Clip')
      y = interp1(b1, T(:), min(max(q, b1(1)), b1(end)), 'linear');
    else
      y = interp1(b1, T(:), q, 'linear', 'extrap');
    end
  else
    b2 = lut.Breakpoints(2).Value(:);
    if strcmp(m.ExtrapMethod, 'Clip')
      y = interp2(b2, b1, T, min(max(q(:, 2), b2(1)), b2(end)), ...
                  min(max(q(:, 1), b1(1)), b1(end)));
    else
      [i, fx] = cell_of(b1, q(:, 1));
      [j, fy] = cell_of(b2, q(:, 2));
      n1 = numel(b1);
      v00 = T(i + (j - 1) * n1); v01 = T(i + j * n1);
      v10 = T(i + 1 + (j - 1) * n1); v11 = T(i + 1 + j * n1);
      a = v00 + (v01 - v00) .* fy;
      b = v10 + (v11 - v10) .* fy;
      y = a + (b - a) .* fx;
    end
  end
  y = s .* y(:);
end

function [k, f] = cell_of(b, u)
% the interval of each u (clamped to the end intervals: linear extrapolation) and its fraction
  k = min(max(sum(u(:) >= b(:).', 2), 1), numel(b) - 1);
  f = (u(:) - b(k)) ./ (b(k + 1) - b(k));
end
"""

_OCTAVE_MAIN = r"""run('{script}');
Q = load('{queries}');
out = struct();
names = fieldnames(Q.lut);
for k = 1:numel(names)
  out.(names{{k}}) = rpt_lut(eval(names{{k}}), rptcal_lookup.(names{{k}}), Q.lut.(names{{k}}));
end
% the runtime's C_h, eta anywhere: zeta clamped, lambda clamped to the usable range, lookup
comp = struct();
names = fieldnames(Q.clamped);
for k = 1:numel(names)
  t = names{{k}};
  tag = regexprep(t, '^(Ch|eta)_', '');
  lut = eval(t);
  q = Q.clamped.(t);
  zb = lut.Breakpoints(1).Value;
  zc = min(max(q(:, 1), zb(1)), zb(end));
  lo = rpt_lut(eval(['lambda_min_' tag]), rptcal_lookup.(['lambda_min_' tag]), zc);
  hi = rpt_lut(eval(['lambda_max_' tag]), rptcal_lookup.(['lambda_max_' tag]), zc);
  comp.(t) = rpt_lut(lut, rptcal_lookup.(t), [zc, min(max(q(:, 2), lo), hi)]);
end
par = [rptcal_params.runner_radius.Value, rptcal_params.runner_area.Value, ...
       rptcal_params.rho.Value, rptcal_params.g.Value];
for r = 1:2
  p = rptcal_params.(sprintf('runner%d', r));
  par = [par, p.J_a.Value, p.J_b.Value, p.alpha_a.Value, p.beta_a.Value];
end
save('-v7', '{results}', 'out', 'comp', 'par');
"""


def _rows(*cols) -> np.ndarray:
    return np.column_stack([np.asarray(c, dtype=float) for c in cols])


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave is not installed (octave-cli/octave "
                                           "not on PATH): the init script is not run")
def test_octave_interpolates_like_the_runtime(exported, bundle_path, tmp_path):
    mat, script = exported
    rng = np.random.default_rng(17)
    emus = {mode: Emulator.from_bundle(bundle_path, mode, 6.0) for mode in MODES}
    bundle = B.load(bundle_path)
    lut: dict[str, np.ndarray] = {}
    clamped: dict[str, np.ndarray] = {}
    want: dict[str, np.ndarray] = {}
    want_clamped: dict[str, np.ndarray] = {}
    n = 150
    for mode, emu in emus.items():
        P = emu.P
        for r in (1, 2):
            tag = f"{mode}_runner{r}"
            ot = int(P[RPT_BASE + R_TAB1 + r - 1])
            rt = bundle.tables[mode].runner(r)
            z, lam = rt.Ch.zeta, rt.Ch.lambda_
            # inside the stability limits: Table2D
            zs = rng.uniform(z[0], z[-1], 20 * n)
            ls = rng.uniform(lam[0], lam[-1], 20 * n)
            keep = np.array([rt.inside(a, b) for a, b in zip(ls, zs, strict=True)])
            zs, ls = zs[keep][:n], ls[keep][:n]
            assert zs.size == n
            for q in ("Ch", "eta"):
                lut[f"{q}_{tag}"] = _rows(zs, ls)
                want[f"{q}_{tag}"] = np.array([rt[q](a, b) for a, b in zip(ls, zs, strict=True)])
            # anywhere, with the runtime's clamps: runner_coefficients
            zq = np.concatenate([rng.uniform(z[0] - 0.2, z[-1] + 0.2, n), z])
            lq = np.concatenate([rng.uniform(lam[0] - 1.0, lam[-1] + 1.0, n),
                                 rng.uniform(lam[0], lam[-1], z.size)])
            cc = [runner_coefficients(P, ot, float(a), float(b)) for a, b in zip(lq, zq,
                                                                                 strict=True)]
            for k, q in enumerate(("Ch", "eta")):
                clamped[f"{q}_{tag}"] = _rows(zq, lq)
                want_clamped[f"{q}_{tag}"] = np.array([c[k] for c in cc])
            # the stability limits: usable_range, on and between the lines and beyond them
            zl = np.concatenate([rng.uniform(z[0] - 0.2, z[-1] + 0.2, n), z])
            ur = [usable_range(P, ot, float(v)) for v in zl]
            for k, q in enumerate(("lambda_min", "lambda_max")):
                lut[f"{q}_{tag}"] = _rows(zl)
                want[f"{q}_{tag}"] = np.array([u[k] for u in ur])
            # four-quadrant: four_quadrant_lookup
            of = int(P[RPT_BASE + R_FQ1 + r - 1])
            xs = rng.uniform(-0.5 * math.pi - 0.05, 0.5 * math.pi + 0.05, n)
            ps = rng.uniform(-math.pi - 0.05, math.pi + 0.05, n)
            fq = [four_quadrant_lookup(P, of, float(a), float(b)) for a, b in zip(xs, ps,
                                                                                 strict=True)]
            for k, q in enumerate(("WH", "WB")):
                lut[f"{q}_{tag}"] = _rows(ps, xs)
                want[f"{q}_{tag}"] = np.array([f[k] for f in fq])
    P = emus["pump"].P
    for r in (1, 2):
        base = EMU_BASE + E_RUNNER + (r - 1) * ER_SIZE
        fe = bundle.friction["emulator"][r]
        w_max = 1.5 * float(np.max(np.abs(fe.node.datasets["omega_fb"])))
        ws = np.concatenate([rng.uniform(-w_max, w_max, n), [0.0]])
        for name, slot in (("fb", ER_FB), ("f_im", ER_FI)):
            lut[f"tau_{name}_runner{r}"] = _rows(ws)
            want[f"tau_{name}_runner{r}"] = np.array(
                [friction_table_torque(P, int(P[base + slot]), float(w)) for w in ws])
        cal = bundle.dtc[r].calibration()
        t_max = 1.3 * float(np.max(np.abs(cal.tau_target)))
        w_max = 1.2 * float(np.max(np.abs(cal.omega)))
        ts = rng.uniform(-t_max, t_max, n + 1)
        wd = np.concatenate([rng.uniform(-w_max, w_max, n), [0.0]])
        lut[f"dtc_runner{r}"] = _rows(ts, wd)
        want[f"dtc_runner{r}"] = np.array([calibrated_setpoint(P, int(P[base + ER_DTC]), float(a),
                                                               float(b))
                                           for a, b in zip(ts, wd, strict=True)])
    queries = tmp_path / "queries.mat"
    scipy.io.savemat(queries, {"lut": lut, "clamped": clamped}, long_field_names=True)
    (tmp_path / "rpt_lut.m").write_text(_OCTAVE_LUT)
    results = tmp_path / "results.mat"
    main = tmp_path / "check_init.m"
    main.write_text(_OCTAVE_MAIN.format(script=script, queries=queries, results=results))
    proc = subprocess.run([OCTAVE, "--no-gui", "-q", "--no-init-file", "--path",
                           str(tmp_path), str(main)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert proc.returncode == 0 and results.exists(), proc.stdout + proc.stderr
    got = scipy.io.loadmat(results, squeeze_me=True, struct_as_record=False)
    assert set(want) == set(got["out"]._fieldnames)
    for name, ref in want.items():
        v = np.atleast_1d(getattr(got["out"], name))
        np.testing.assert_allclose(v, ref, rtol=1e-12, atol=1e-12, err_msg=name)
    for name, ref in want_clamped.items():
        v = np.atleast_1d(getattr(got["comp"], name))
        np.testing.assert_allclose(v, ref, rtol=1e-12, atol=1e-12, err_msg=name)
    par = [P[RPT_BASE + R_RADIUS], P[RPT_BASE + R_AREA], P[RPT_BASE + R_RHO], P[RPT_BASE + R_G]]
    for r in (1, 2):
        base = EMU_BASE + E_RUNNER + (r - 1) * ER_SIZE
        par += [P[base + ER_JA], P[base + ER_JB], P[base + ER_ALPHA], P[base + ER_BETA]]
    np.testing.assert_array_equal(got["par"], par)


# --- (b) labelled HDF5 tables ----------------------------------------------------------------------

def test_tables_carry_dimension_scales_and_units(labelled):
    with h5py.File(labelled, "r") as fh:
        for mode in MODES:
            g = f"/tables/{mode}/runner1"
            for name in ("Ch", "eta"):
                ds = fh[f"{g}/{name}"]
                assert [ds.dims[i][0].name for i in range(2)] == [f"{g}/zeta", f"{g}/lambda"]
                assert ds.attrs["units"] == "1"
            assert fh[f"{g}/lambda_min"].dims[0][0].name == f"{g}/zeta"
            assert fh[f"{g}/zeta"].is_scale and fh[f"{g}/lambda"].is_scale
            wh = fh[f"{g}/four_quadrant/WH"]
            assert [wh.dims[i][0].name for i in range(2)] == [f"{g}/four_quadrant/psi",
                                                              f"{g}/four_quadrant/x"]
            assert fh[f"{g}/four_quadrant/x"].attrs["units"] == "rad"
        dtc = fh["/dtc/runner2/tau_setpoint"]
        assert [dtc.dims[i][0].name for i in range(2)] == ["/dtc/runner2/tau_target",
                                                           "/dtc/runner2/omega"]
        assert dtc.attrs["units"] == "N·m" and fh["/dtc/runner2/omega"].attrs["units"] == "rad/s"
        err = fh["/dtc/runner2/error"]
        assert [err.dims[i][0].name for i in range(2)] == ["/dtc/runner2/tau_set_meas",
                                                           "/dtc/runner2/omega_meas"]
        fb = fh["/friction/emulator/runner1/tau_fb"]
        assert fb.dims[0][0].name == "/friction/emulator/runner1/omega_fb"
        assert fh["/rig/conduit/segment_length"].attrs["units"] == "m"
        assert not len(fh["/provenance/path"].attrs)                   # not a table: unlabelled


def test_labels_leave_hash_diff_and_validation_alone(bundle_path, labelled, tmp_path,
                                                     loader_with_labels):
    copy = tmp_path / "copy.h5"
    shutil.copy(bundle_path, copy)
    copy.chmod(0o644)
    assert labels.label_file(copy) > 50
    tree = read_tree(copy)
    assert content_hash(tree) == tree["/"].attrs["content_sha256"]    # labels are not hashed
    assert B.diff(bundle_path, copy)["identical"]
    for path in (copy, labelled, bundle_path):     # labelled and unlabelled (old) bundles
        v = B.validate(path)
        assert v["valid"] and v["hash_ok"], v["error"]
        B.load(path)
    assert Emulator.from_bundle(labelled, "pump", 6.0).params.mode == "pump"
    assert labels.foreign_objects(bundle_path) == []


@pytest.mark.parametrize("edit, message", [
    (lambda f: f["/tables/pump/runner1/Ch"].attrs.__setitem__("note", "x"),
     "/tables/pump/runner1/Ch: dataset attributes are not part of a bundle (note;"),
    (lambda f: f["/dtc/runner1/tau_setpoint"].attrs.__setitem__("units", "kN·m"),
     "/dtc/runner1/tau_setpoint: units = 'kN·m', the layout says 'N·m'"),
    (lambda f: f["/provenance/path"].attrs.__setitem__("units", "1"),
     "/provenance/path: dataset attributes are not part of a bundle"),
    (lambda f: f["/tables/pump/runner1/zeta"].attrs.__delitem__("units"),
     "/tables/pump/runner1/zeta: incomplete label (missing units)"),
    (lambda f: (f["/tables/pump/runner1/Ch"].dims[1].detach_scale(
        f["/tables/pump/runner1/lambda"]), f["/tables/pump/runner1/Ch"].dims[1].attach_scale(
        f["/tables/pump/runner2/lambda"])),
     "/tables/pump/runner1/Ch: axis 1 is not attached to exactly the scale 'lambda'"),
])
def test_tampered_labels_are_refused(labelled, tmp_path, loader_with_labels, edit, message):
    p = tmp_path / "tampered.h5"
    shutil.copy(labelled, p)
    p.chmod(0o644)
    with h5py.File(p, "r+") as fh:
        edit(fh)
    v = B.validate(p)
    assert v["hash_ok"] and not v["valid"]
    assert any(e.startswith(message) for e in v["errors"]), v["errors"]


def test_build_labels_by_default_and_not_when_told(frags):
    """``bundle build`` labels the tables unless ``labels=False``; both files load (their
    hashes verify: the labels are outside them)."""
    tmp, paths = frags
    on = B.build(paths, tmp / "truth" / "rig.toml", "probe", tmp / "probe-on").path
    off = build_mod.build(paths, tmp / "truth" / "rig.toml", "probe", tmp / "probe-off",
                  labels=False).path
    with h5py.File(on, "r") as fh:
        assert fh["/dtc/runner1/omega"].is_scale
    with h5py.File(off, "r") as fh:
        assert not fh["/dtc/runner1/omega"].attrs
    assert labels.foreign_objects(on) == [] == labels.foreign_objects(off)
    assert B.load(on).content_sha256 and B.load(off).content_sha256
    assert B.validate(on)["valid"] and B.validate(off)["valid"]


def test_xarray_reads_the_tables_labelled(labelled):
    xr = pytest.importorskip("xarray", reason="xarray is not installed (h5py checks above)")
    pytest.importorskip("h5netcdf", reason="h5netcdf is not installed (h5py checks above)")
    tree = read_tree(labelled)
    ds = xr.open_dataset(labelled, group="/tables/pump/runner1", engine="h5netcdf")
    assert ds["Ch"].dims == ("zeta", "lambda") and ds["lambda_min"].dims == ("zeta",)
    np.testing.assert_array_equal(ds["zeta"].values, tree["/tables/pump/runner1"].datasets["zeta"])
    assert ds["Ch"].attrs["units"] == "1"
    ds = xr.open_dataset(labelled, group="/dtc/runner1", engine="h5netcdf")
    assert ds["tau_setpoint"].dims == ("tau_target", "omega")
    assert ds["tau_setpoint"].attrs["units"] == "N·m" and ds["omega"].attrs["units"] == "rad/s"
    ds = xr.open_dataset(labelled, group="/tables/turbine/runner2/four_quadrant",
                         engine="h5netcdf")
    assert ds["WB"].dims == ("psi", "x") and ds["x"].attrs["units"] == "rad"
    ds.close()


def test_labels_derived_from_the_layout():
    lab = labels.dataset_labels("/tables/pump/runner1", {
        "lambda": ((5,), "f"), "zeta": ((3,), "f"), "Ch": ((3, 5), "f"), "eta": ((5, 3), "f"),
        "lambda_min": ((3,), "f"), "n_points": ((3,), "i")})
    assert lab["Ch"] == labels.Label("1", dims=("zeta", "lambda"))
    assert lab["eta"] == labels.Label("1")          # a shape the layout does not describe
    assert lab["zeta"].scale and "n_points" not in lab
    assert labels.dataset_labels("/inertia/emulator/runner1", {"J_tests": ((3,), "f")}) == {}
    assert Path(labels.__file__).name == "labels.py"
