"""The Python API a pandas user expects (issue #15, item 8).

The stage functions take each log as a path or a DataFrame, ``output`` is optional, and they
return result objects that are the summary dicts of before (a Mapping) with ``.to_frame()``,
``.plot()`` and ``.save()``; ``bundle_inspect/validate/diff`` return Mapping results with
``.to_frame()``. Numbers are checked against the synthetic rig's truth (``datasets/truth.json``,
and the analytic staircases below), never against themselves; DataFrame and file inputs must
give the very same numbers.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil

import h5py
import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

import rptcal
from rptcal.cli import app
from rptcal.commands.results import SummaryResult
from rptcal.errors import InputError, OutputExistsError
from rptcal.io.hdf5tree import read_tree
from rptcal.io.sources import frame_sha256

FRICTION_KEYS = ("alpha", "beta", "alpha_std", "beta_std", "n_plateaus", "rmse", "lut_omega",
                 "lut_tau")


def staircase(seed: int, alpha: float = 0.02, beta: float = 2.0, dt: float = 1e-3):
    """A friction staircase of one drivetrain with τ_f = α·ω + β (eq. 10) plus an inertia term
    and sensor noise, on an encoder of 4096 lines; 8 plateaus of 2.5 s."""
    rng = np.random.default_rng(seed)
    levels = np.linspace(15.0, 135.0, 8) + rng.uniform(-2.0, 2.0, 8)
    parts, now = [], 0.0
    for level in levels:
        x = np.linspace(0.0, 1.0, 400, endpoint=False)
        parts += [now + (level - now) * 0.5 * (1 - np.cos(np.pi * x)), np.full(2500, level)]
        now = level
    w = np.concatenate(parts)
    q = 2 * np.pi / (4096 * dt)
    counts = np.floor((np.cumsum(w) * dt + 0.2) / q / dt)
    w_enc = np.diff(counts, prepend=counts[0] - w[0] / q) * q
    tau = alpha * w + beta + 0.4 * np.gradient(w, dt) + rng.normal(0.0, 0.05, w.size)
    return pd.DataFrame({"t": np.arange(w.size) * dt, "omega1": w_enc, "tau1": tau})


def same_numbers(a, b, names=()):
    """Every number of two summaries equal (NaN equal to NaN), the same keys; in texts the
    files' names (``names``: pairs of file, DataFrame name) may differ."""
    if isinstance(a, dict | SummaryResult):
        assert set(a) == set(b)
        for k in a:
            same_numbers(a[k], b[k], names)
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            same_numbers(x, y, names)
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b)
    elif isinstance(a, str):
        for file, frame in names:
            a = a.replace(str(file), frame)
        assert a == b
    else:
        assert type(a) is type(b) and a == b


def test_dataframe_gives_the_file_numbers_over_seeds(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for seed in (0, 1, 2):
        frame = staircase(seed)
        path = tmp_path / f"stair{seed}.parquet"
        frame.to_parquet(path, index=False)
        from_file = rptcal.fit_friction(path, setup="hydraulic", offset=0.0)
        from_frame = rptcal.fit_friction(frame, setup="hydraulic", offset=0.0)
        same_numbers(dict(from_file), dict(from_frame))
        r = from_frame["runner1"]
        assert r["alpha"] == pytest.approx(0.02, rel=0.01)         # the truth of the staircase
        assert r["beta"] == pytest.approx(2.0, rel=0.01)
        assert r["n_plateaus"] == 8
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stair0.parquet", "stair1.parquet",
                                                           "stair2.parquet"]  # output=None


@pytest.fixture(scope="module")
def hydraulic(datasets_dir, tmp_path_factory):
    """Hydraulic friction and inertia of the committed datasets, from files and from frames."""
    d = datasets_dir
    out = tmp_path_factory.mktemp("api_h")
    logs = [d / f"coastdown_hydraulic_{i}.parquet" for i in (1, 2, 3)]
    fric = rptcal.fit_friction([d / "friction_hydraulic.parquet"], setup="hydraulic",
                               output=out / "fh.h5", offset_from=logs)
    frame = pd.read_parquet(d / "friction_hydraulic.parquet")
    zeros = [pd.read_parquet(p) for p in logs]
    fric_df = rptcal.fit_friction(frame, setup="hydraulic", offset_from=zeros)
    steps = d / "torquestep_hydraulic.parquet"
    inert = rptcal.identify_inertia(logs, friction=out / "fh.h5", setup="hydraulic",
                                    torque_steps=[steps])
    inert_df = rptcal.identify_inertia([rptcal.read_table(p) for p in logs],
                                       friction=out / "fh.h5", setup="hydraulic",
                                       torque_steps=pd.read_parquet(steps))
    names = [(d / "friction_hydraulic.parquet", "<DataFrame 1>"),
             *((p, f"<DataFrame {k}>") for k, p in enumerate(logs, start=1)),
             (steps, "<DataFrame 4>")]
    return {"dir": out, "fric": fric, "fric_df": fric_df, "frame": frame, "zeros": zeros,
            "inert": inert,
            "inert_df": inert_df, "names": names}


def test_hydraulic_stages_from_frames(hydraulic, truth, datasets_dir):
    same_numbers(dict(hydraulic["fric"]), dict(hydraulic["fric_df"]), hydraulic["names"][:1])
    same_numbers(dict(hydraulic["inert"]), dict(hydraulic["inert_df"]), hydraulic["names"][1:])
    for r in ("runner1", "runner2"):
        want = truth["friction"]["hydraulic"][r]
        assert hydraulic["fric_df"][r]["alpha"] == pytest.approx(want["alpha"], rel=0.005)
        assert hydraulic["inert_df"][r]["J"] == pytest.approx(truth["inertia"]["hydraulic"][r],
                                                              rel=0.005)
        assert hydraulic["inert_df"][r]["J_steps"] == pytest.approx(
            truth["inertia"]["hydraulic"][r], rel=0.005)
    # the frames are named in order, logs first, and hashed by their values
    prov = hydraulic["inert_df"].fragment.provenance
    assert [p.path for p in prov[:4]] == [f"<DataFrame {k}>" for k in (1, 2, 3, 4)]
    assert prov[0].sha256 == frame_sha256(pd.read_parquet(datasets_dir /
                                                          "coastdown_hydraulic_1.parquet"))
    assert hydraulic["inert_df"]["runner1"]["step_logs"] == ["<DataFrame 4>"]
    assert [p.path for p in hydraulic["fric_df"].fragment.provenance] == ["<DataFrame 1>"]
    assert hydraulic["fric_df"]["runner1"]["offset_source"].startswith("standstill")


def test_frame_hash_is_of_the_values():
    frame = pd.DataFrame({"t": [0.0, 0.5], "omega1": np.array([1.0, np.nan], dtype=np.float32)})
    h = hashlib.sha256(b"rptcal.frame-values.v1\n")      # the recipe of the docstring, by hand
    h.update(b"t\x002\x00f8\x00" + np.array([0.0, 0.5], "<f8").tobytes())
    h.update(b"omega1\x002\x00f8\x00" + np.array([1.0, np.nan], "<f8").tobytes())
    assert frame_sha256(frame) == h.hexdigest()
    same = frame.astype({"omega1": float}).set_axis([7, 8])
    same.attrs["path"] = "elsewhere.csv"
    assert frame_sha256(same) == h.hexdigest()           # dtype, index, attrs: not hashed
    changed = frame.copy()
    changed.loc[1, "t"] = 0.5000001
    assert frame_sha256(changed) != h.hexdigest()


def test_emulator_friction_and_dtc_from_frames(datasets_dir, tmp_path, truth):
    d = datasets_dir
    files = [d / "friction_emulator_im.parquet", d / "friction_emulator_pmsm.parquet"]
    fe = rptcal.fit_friction(files, setup="emulator", output=tmp_path / "fe.h5")
    fe_df = rptcal.fit_friction([pd.read_parquet(p) for p in files], setup="emulator",
                                component=["im", "pmsm"])
    same_numbers(dict(fe), dict(fe_df))
    for r in ("runner1", "runner2"):      # the drivetrain's eq. (10) over the truth's fit range
        want = truth["friction"]["emulator"][r]
        assert fe_df[r]["alpha"] == pytest.approx(want["alpha"], rel=0.01)
        assert fe_df[r]["beta"] == pytest.approx(want["beta"], rel=0.01)
    frame = fe_df.to_frame()
    assert list(frame["component"]) == ["drivetrain", "im", "pmsm"] * 2
    im1 = frame[(frame.runner == 1) & (frame.component == "im")].iloc[0]
    with h5py.File(tmp_path / "fe.h5") as fh:                # the values the fragment stores
        g = fh["friction/emulator/runner1"].attrs
        assert im1["alpha"] == g["alpha_im"] and im1["J"] == g["J_im"]
    dtc = rptcal.calibrate_dtc([d / "dtc_map.parquet"], reference="airgap",
                               friction=tmp_path / "fe.h5")
    dtc_df = rptcal.calibrate_dtc(pd.read_parquet(d / "dtc_map.parquet"), reference="airgap",
                                  friction=tmp_path / "fe.h5")
    same_numbers(dict(dtc), dict(dtc_df))
    for r in ("runner1", "runner2"):
        lag = truth["dtc"][r]["drive"]["lag"]
        assert dtc_df[r]["drive_lag"] == pytest.approx(lag, rel=0.1)
    f = dtc_df.to_frame()
    assert list(f.columns[:2]) == ["runner", "reference"] and list(f["runner"]) == [1, 2]
    assert f.attrs["units"]["drive_lag"] == "s" and f.attrs["units"]["raw_rmse"] == "N·m"
    assert (f["calibrated_rmse"] < f["raw_rmse"]).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fe.h5"]


def test_results_behave_like_the_dicts(hydraulic):
    fric = hydraulic["fric"]
    plain = dict(fric)
    assert list(fric.keys()) == ["runner1", "runner2"] and len(fric) == 2
    assert set(FRICTION_KEYS) <= set(fric["runner1"]) and isinstance(fric["runner1"], dict)
    assert json.loads(json.dumps(plain)) == json.loads(json.dumps(fric.summary))
    assert fric == plain and "runner1" in fric
    with pytest.raises(TypeError):
        fric["runner3"] = {}                                   # read-only, as a Mapping


def test_to_frame_columns_and_units(hydraulic):
    frame = hydraulic["fric"].to_frame()
    assert list(frame.columns) == ["setup", "runner", "component", "alpha", "alpha_std", "beta",
                                   "beta_std", "n_plateaus", "rmse", "offset", "offset_std",
                                   "offset_source", "J", "J_std"]
    assert list(frame["runner"]) == [1, 2]
    assert frame.attrs["units"]["alpha"] == "N·m·s" and frame.attrs["units"]["beta_std"] == "N·m"
    assert frame.loc[1, "beta"] == hydraulic["fric"]["runner2"]["beta"]
    long = hydraulic["fric"].to_frame(long=True)
    assert list(long.columns) == ["setup", "runner", "component", "parameter", "value",
                                  "uncertainty", "unit"]
    a2 = long[(long.runner == 2) & (long.parameter == "alpha")].iloc[0]
    assert (a2.value, a2.uncertainty, a2.unit) == (frame.loc[1, "alpha"],
                                                   frame.loc[1, "alpha_std"], "N·m·s")
    assert "J" not in set(long.parameter)        # no inertia in a hydraulic friction fit
    inert = hydraulic["inert"].to_frame()
    assert inert.attrs["units"]["J"] == "kg·m²" and inert.attrs["units"]["omega_end"] == "rad/s"
    assert list(inert["J_u"]) == [hydraulic["inert"][r]["J_u"] for r in ("runner1", "runner2")]
    assert list(inert["n_steps"]) == [15, 15]


def test_save_writes_the_fragment_of_output(hydraulic, tmp_path, datasets_dir):
    frame = hydraulic["frame"]
    direct = tmp_path / "direct.h5"
    rptcal.fit_friction(frame, setup="hydraulic", output=direct, offset_from=hydraulic["zeros"])
    saved = hydraulic["fric_df"].save(tmp_path / "saved.h5")
    assert saved == tmp_path / "saved.h5"
    a, b = read_tree(direct), read_tree(saved)
    assert set(a) == set(b)
    for group in a:
        if group == "/provenance":
            continue
        ra = {k: v for k, v in a[group].attrs.items() if k != "created"}
        rb = {k: v for k, v in b[group].attrs.items() if k != "created"}
        assert ra.keys() == rb.keys() and json.dumps(ra, default=str) == json.dumps(rb, default=str)
        assert a[group].datasets.keys() == b[group].datasets.keys()
        for name, values in a[group].datasets.items():
            np.testing.assert_array_equal(values, b[group].datasets[name])
    assert list(a["/provenance"].datasets["sha256"]) == list(b["/provenance"].datasets["sha256"])
    built = rptcal.bundle_build([saved], rig=datasets_dir / "rig.toml", name="api",
                                out_dir=tmp_path / "bundles")
    assert built["version"] == 1
    # the checks of output=: no overwrite, an HDF5 suffix, never an input
    with pytest.raises(OutputExistsError):
        hydraulic["fric_df"].save(saved)
    with pytest.raises(InputError, match="HDF5 fragment"):
        hydraulic["fric_df"].save(tmp_path / "f.csv")
    with pytest.raises(InputError, match="is an input"):
        hydraulic["fric"].save(datasets_dir / "friction_hydraulic.parquet", force=True)


def test_plot_returns_the_figure(hydraulic):
    fig = hydraulic["fric_df"].plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 2          # one panel per runner
    assert fig.axes[0].get_title() == "runner1" and fig.axes[0].lines
    cd = hydraulic["inert"].plot()
    assert isinstance(cd, Figure) and len([a for a in cd.axes if a.get_visible()]) == 6
    mine = Figure()
    axes = mine.subplots(1, 2)
    assert hydraulic["fric"].plot(ax=axes) is mine
    assert [a.get_title() for a in axes] == ["runner1", "runner2"] and axes[1].lines
    with pytest.raises(ValueError, match="2 panel"):
        hydraulic["fric"].plot(ax=axes[0])


def test_missing_column_same_error_as_a_file(tmp_path):
    frame = staircase(0)
    for drop, channel in (("tau1", "tau1"), ("t", "t")):
        part = frame.drop(columns=[drop])
        path = tmp_path / f"no_{drop}.parquet"
        part.to_parquet(path, index=False)
        with pytest.raises(InputError) as from_file:
            rptcal.fit_friction(path, setup="hydraulic")
        with pytest.raises(InputError) as from_frame:
            rptcal.fit_friction([part], setup="hydraulic")
        assert str(from_frame.value) == str(from_file.value).replace(str(path), "<DataFrame 1>")
        assert f"'{channel}'" in str(from_frame.value) and "\n" not in str(from_frame.value)
    late = frame.copy()
    late.loc[100, "t"] = late.loc[99, "t"]
    with pytest.raises(InputError, match=r"^<DataFrame 1>: column 't', row 101: time not incr"):
        rptcal.fit_friction(late, setup="hydraulic")
    with pytest.raises(InputError, match=r"column 'omega1 \[rpm\]'.*SI"):
        rptcal.fit_friction(frame.rename(columns={"omega1": "omega1 [rpm]"}), setup="hydraulic")
    with pytest.raises(InputError, match="path or a pandas DataFrame, got int"):
        rptcal.fit_friction([3], setup="hydraulic")
    indexed = rptcal.fit_friction(frame.set_index("t"), setup="hydraulic", offset=0.0)
    assert indexed["runner1"]["n_plateaus"] == 8                     # a 't' index is 't'
    for stage, kwargs in ((rptcal.calibrate_dtc, {}),            # no tau_set1: not a DTC map
                          (rptcal.identify_inertia, {"friction": [], "setup": "hydraulic"})):
        part = frame[["t", "tau1"]] if stage is rptcal.identify_inertia else frame
        path = tmp_path / "part.parquet"
        part.to_parquet(path, index=False)
        with pytest.raises(InputError) as from_file:
            stage(path, **kwargs)
        with pytest.raises(InputError) as from_frame:
            stage(part, **kwargs)
        assert str(from_frame.value) == str(from_file.value).replace(str(path), "<DataFrame 1>")


def test_one_frame_for_both_machines(tmp_path):
    frame = staircase(2)
    with pytest.raises(InputError, match=r"^<DataFrame 2>: given as the pmsm log but the same "
                                         r"DataFrame as the im log <DataFrame 1>"):
        rptcal.fit_friction([frame, frame], setup="emulator", component=["im", "pmsm"])
    with pytest.raises(InputError, match="same content"):
        rptcal.fit_friction([frame, frame.copy()], setup="emulator", component=["im", "pmsm"])
    with pytest.raises(InputError, match=r"^<DataFrame 1>: cannot tell .* a DataFrame has no"):
        rptcal.fit_friction(frame, setup="emulator")


def test_cli_still_requires_the_output(tmp_path):
    path = tmp_path / "s.parquet"
    staircase(1).to_parquet(path, index=False)
    res = CliRunner().invoke(app, ["fit-friction", str(path), "--setup", "hydraulic"])
    assert res.exit_code == 2 and "--output" in res.stderr
    res = CliRunner().invoke(app, ["fit-friction", str(path), "--setup", "hydraulic", "--offset",
                                   "0", "-o", str(tmp_path / "f.h5"), "--json"])
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["output"] == str(tmp_path / "f.h5") and out["units"]["alpha"] == "N·m·s"
    assert out["runner1"]["alpha"] == pytest.approx(0.02, rel=0.01)


def test_bundle_results(hydraulic, datasets_dir, tmp_path):
    rig, out = datasets_dir / "rig.toml", tmp_path / "b"
    frag = hydraulic["dir"] / "fh.h5"
    first = rptcal.bundle_build([frag], rig=rig, name="api", out_dir=out)["path"]
    robust = rptcal.fit_friction(hydraulic["frame"], setup="hydraulic", robust="huber")
    second = rptcal.bundle_build([robust.save(tmp_path / "fh2.h5")], rig=rig, name="api",
                                 out_dir=out)["path"]
    inspected = rptcal.bundle_inspect(second)
    assert json.loads(json.dumps(dict(inspected), default=str))["version"] == 2
    table = inspected.to_frame()
    assert list(table.columns) == ["group", "parameter", "value", "uncertainty", "unit"]
    alpha = table[(table.group == "/friction/hydraulic/runner1") & (table.parameter == "alpha")]
    with h5py.File(second) as fh:
        stored = fh["friction/hydraulic/runner1"].attrs
        assert alpha.value.item() == stored["alpha"]
        assert alpha.uncertainty.item() == stored["alpha_std"] and alpha.unit.item() == "N·m·s"
        assert table[table.parameter == "runner_radius"].value.item() == \
            fh["rig/machine"].attrs["runner_radius"]
    valid = rptcal.bundle_validate(second)
    assert bool(valid) and valid["valid"] is True
    assert set(valid.to_frame()["kind"]) <= {"warning", "missing", "unresolved"}
    bad = tmp_path / "tampered.h5"
    shutil.copyfile(second, bad)
    with h5py.File(bad, "r+") as fh:
        fh["friction/hydraulic/runner1"].attrs["alpha"] = 1.0
    invalid = rptcal.bundle_validate(bad)
    assert not invalid and "error" in set(invalid.to_frame()["kind"])
    diff = rptcal.bundle_diff(first, second)
    changes = diff.to_frame()
    row = changes[(changes.kind == "parameter") & (changes.name == "alpha")
                  & (changes.group == "/friction/hydraulic/runner1")].iloc[0]
    assert row.old == hydraulic["fric"]["runner1"]["alpha"]
    assert row.new == robust["runner1"]["alpha"] and row.unit == "N·m·s"
    assert row.rel_change == pytest.approx(row.new / row.old - 1.0)


def test_figure_without_a_fragment(tmp_path):
    fig = tmp_path / "fig.png"
    result = rptcal.fit_friction(staircase(3), setup="hydraulic", offset=0.0, plot=fig)
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"] and result.output is None
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(OutputExistsError):
        rptcal.fit_friction(staircase(3), setup="hydraulic", offset=0.0, plot=fig)
    with pytest.raises(InputError, match="unknown figure format"):
        rptcal.fit_friction(staircase(3), setup="hydraulic", plot=tmp_path / "fig.h5")
