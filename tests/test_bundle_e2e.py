"""End to end on the committed synthetic datasets: real stage fragments → bundle → truth.

The bundle's own computation is the emulator drivetrain friction (IM + AF-PMSM) and eq. (9)'s
τ_fb; both are checked against the true friction of the synthetic rig, and the bundle built from
separate ``im`` and ``pmsm`` fragments must equal the one built from a fragment holding both.
"""

from __future__ import annotations

import numpy as np
import pytest

import rptcal.bundle as B
from rptcal.bundle.diff import diff_trees


@pytest.fixture(scope="module")
def fragments(datasets_dir, tmp_path_factory):
    from rptcal.commands.calibrate_dtc import calibrate_dtc
    from rptcal.commands.fit_friction import fit_friction

    tmp = tmp_path_factory.mktemp("e2e")
    im, pm = datasets_dir / "friction_emulator_im.parquet", \
        datasets_dir / "friction_emulator_pmsm.parquet"
    out = {"im": tmp / "fe_im.h5", "pmsm": tmp / "fe_pmsm.h5", "both": tmp / "fe_both.h5",
           "dtc": tmp / "dtc.h5"}
    fit_friction([im], setup="emulator", component="im", output=out["im"])
    fit_friction([pm], setup="emulator", component="pmsm", output=out["pmsm"])
    fit_friction([im, pm], setup="emulator", component=["im", "pmsm"], output=out["both"])
    calibrate_dtc([datasets_dir / "dtc_map.parquet"], output=out["dtc"], reference="shaft")
    return tmp, out, datasets_dir / "rig.toml"


def test_complete_bundle_from_every_stage(fragments, datasets_dir, truth):
    from rptcal.commands.build_tables import build_tables
    from rptcal.commands.fit_friction import fit_friction
    from rptcal.commands.identify_inertia import identify_inertia
    from rptcal.io.fragment import read_fragment

    tmp, f, rig = fragments
    d = datasets_dir
    more = {k: tmp / f"{k}.h5" for k in ("tables", "fh", "ih", "ie")}
    build_tables([d / "cfd_runs.parquet"], rig=rig, output=more["tables"])
    fit_friction([d / "friction_hydraulic.parquet"], setup="hydraulic", output=more["fh"])
    identify_inertia(sorted(d.glob("coastdown_hydraulic_*.parquet")), friction=more["fh"],
                     setup="hydraulic", output=more["ih"])
    identify_inertia(sorted(d.glob("coastdown_emulator_*.parquet")),
                     friction=[f["im"], f["pmsm"]], setup="emulator", output=more["ie"])
    frags = [more["tables"], more["fh"], f["im"], f["pmsm"], more["ih"], more["ie"], f["dtc"]]
    res = B.build(frags, rig, "calib", tmp / "complete", require_complete=True)
    v = B.validate(res.path, require_complete=True)
    assert v["valid"] and v["complete"], v["errors"]
    b = B.load(res.path)
    # stage values pass through unchanged
    for path, gp in ((more["fh"], "/friction/hydraulic/runner2"),
                     (more["ie"], "/inertia/emulator/runner1"),
                     (more["tables"], "/tables/pump/runner1")):
        node = read_fragment(path).groups[gp]
        assert b.group(gp).attrs == node.attrs
        for k, arr in node.datasets.items():
            np.testing.assert_array_equal(b.group(gp).datasets[k], arr)
    # and the chain recovers the truth: eq. (11) with the identified friction gives J within
    # 1 % (the friction is identified to ~0.5 %; the spread over the three tests is 4e-5 kg·m²)
    rm = truth["rig_model"]
    for r in (1, 2):
        em = rm["emulator"][f"runner{r}"]
        assert b.group(f"/inertia/emulator/runner{r}").attrs["J"] == \
            pytest.approx(em["inertia_im"] + em["inertia_pmsm"], rel=0.01)
        assert b.group(f"/inertia/hydraulic/runner{r}").attrs["J"] == \
            pytest.approx(rm["hydraulic"][f"runner{r}"]["inertia"], rel=0.01)
    # the exported Simulink tables are NaN-free and equal the bundle's inside the limits
    import scipy.io

    out = tmp / "complete.mat"
    B.export(res.path, out)
    m = scipy.io.loadmat(out, simplify_cells=True)
    for mode in ("pump", "turbine"):
        t = m["tables"][mode]["runner1"]
        ch = b.group(f"/tables/{mode}/runner1").datasets["Ch"]
        assert np.isfinite(t["Ch_filled"]).all() and np.isfinite(t["eta_filled"]).all()
        np.testing.assert_array_equal(t["Ch_filled"][np.isfinite(ch)], ch[np.isfinite(ch)])


def test_drivetrain_matches_truth_and_fit_friction(fragments, truth):
    from rptcal.synth.rig_model import ReferenceRig

    tmp, f, rig = fragments
    sep = B.build([f["im"], f["pmsm"], f["dtc"]], rig, "sep", tmp / "b")
    both = B.build([f["both"], f["dtc"]], rig, "both", tmp / "b")
    a, b = B.load(sep.path), B.load(both.path)            # both valid
    d = diff_trees(a.tree, b.tree)
    # the drivetrain formed by the bundle from two fragments is the one fit-friction forms from
    # both logs at once: same tables, same α, β (same computation, bit for bit)
    assert [p for p in d["parameters"] if p["group"].startswith("/friction")] == []
    assert [t for t in d["tables"] if t["group"].startswith("/friction")] == []

    model = ReferenceRig.from_truth(truth)
    for r in (1, 2):
        node = a.group(f"/friction/emulator/runner{r}")
        w, tau = node.datasets["omega"], node.datasets["tau"]
        # where both machines were measured; outside it one table is extrapolated (SPEC §4.2)
        lo = max(node.datasets["omega_im"][0], node.datasets["omega_pmsm"][0])
        hi = min(node.datasets["omega_im"][-1], node.datasets["omega_pmsm"][-1])
        sel = (w >= lo) & (w <= hi)
        assert sel.sum() >= 10
        true = model.true_friction("emulator", r, "drivetrain", w[sel])
        # Each machine table carries the zero offset of the torque sensor in its log (truth.json;
        # a log in one direction of rotation cannot tell it from β), so the reference is the
        # true friction plus those offsets.
        offsets = truth["logs"]
        off_im = offsets["friction_emulator_im.parquet"]["torque_offset"][f"tau{r}"]
        off_pm = offsets["friction_emulator_pmsm.parquet"]["torque_offset"][f"tau{r}"]
        # plateau means average ~1.5 s of 1 kHz samples (fit rmse ≈ 0.01–0.02 N·m per machine,
        # largest error seen 0.018 N·m); 0.04 N·m is about 2 % of the drivetrain friction
        np.testing.assert_allclose(tau[sel], true + off_im + off_pm, atol=0.04)
        # eq. (9) with a 'shaft' DTC map: τ_fb is the AF-PMSM alone, its table as measured
        assert node.attrs["eq9_friction"] == "pmsm"
        wf, tf = node.datasets["omega_fb"], node.datasets["tau_fb"]
        np.testing.assert_array_equal(wf, node.datasets["omega_pmsm"])
        np.testing.assert_array_equal(tf, node.datasets["tau_pmsm"])
        np.testing.assert_allclose(tf, model.true_friction("emulator", r, "pmsm", wf) + off_pm,
                                   atol=0.04)
        # α, β of the drivetrain, for information: eq. (10) least squares over the breakpoints
        # where both machines were measured. The true friction has a small γ·ω² term besides
        # eq. (10) (truth.json), so the reference is the same least-squares line through the TRUE
        # friction at those speeds (numpy, independent of rptcal.friction); the plateau noise
        # moves α by ~6e-5 N·m·s (its standard error), so 3 % (3e-4) and 2 % of β are ample.
        X = np.column_stack([w[sel], np.sign(w[sel])])
        (a_ref, b_ref), *_ = np.linalg.lstsq(X, true + off_im + off_pm, rcond=None)
        assert node.attrs["alpha"] == pytest.approx(a_ref, rel=0.03)
        assert node.attrs["beta"] == pytest.approx(b_ref, rel=0.02)
    v = B.validate(sep.path)
    assert v["valid"], v["errors"]
