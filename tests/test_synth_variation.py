"""Varied synthetic test shapes (issue 13, items 4 and 6): truth recovered over 20 seeds.

The logs are made here with the experiment functions of the synthetic rig and a short plan (the
full ``rptcal synth`` takes minutes): per seed, :func:`rptcal.synth.vary` draws the shapes (hold
0–10 s before each release, ramp rates, release by setpoint drop or torque ramp, sensor offsets
up to 0.5 N·m, a Stribeck term, a friction drift), and a hydraulic friction staircase (15.72 rad/s
steps to 126 rad/s, up and down), a hydraulic coast-down from 120 rad/s and the torque-step
tests of both setups (at 50 and 100 rad/s) are simulated for all 20 seeds side by side in one
run of :func:`rptcal.synth.experiments.simulate`, measured (encoder, sensor noise, offsets,
outliers, gaps) and written to Parquet; then ``fit-friction`` and ``identify-inertia`` run on the
files as a user would and their results are compared with the rig's truth.

Tolerances: the issue's targets, α, β and J within 0.5 %, the sensor offset within 0.01 N·m.
What the shapes add to the error, by construction of the draws: the friction drift (±0.3 % over
a log, centred) averages out of the up-and-down staircase and leaves ≤ 0.15 % in a coast-down;
the Stribeck term (≤ 50 % of β, width ≤ 0.6 rad/s) acts below the lowest plateau and changes
eq. (11) by ≤ s·ω_s·0.9/((1+s)·Δω) ≤ 0.15 % over Δω = 120 rad/s; the measurement leaves
≈ 0.15 % (1σ) on α, ≈ 0.1 % on β and J, ≈ 0.003 N·m on the offset from 5–9 s of standstill.
"""

from __future__ import annotations

import numpy as np
import pytest

from rptcal.commands.fit_friction import fit_friction
from rptcal.commands.identify_inertia import identify_inertia
from rptcal.io.tables import write_table
from rptcal.synth import ExperimentPlan, MeasurementModel, ReferenceRig, vary
from rptcal.synth.experiments import (
    _coastdown_logs,
    _friction_logs,
    measure_log,
    simulate,
    torquestep_logs,
)

SEEDS = range(1, 21)
DT = 1e-3
BASE = ExperimentPlan(speed_step=15.72, n_steps=8, plateau_hold=2.0,
                      hydraulic_starts=((120.0, 120.0),) * 3,
                      emulator_starts=((60.0, 60.0),) * 3,
                      torquestep_speeds=(50.0, 100.0))


@pytest.fixture(scope="module")
def varied(tmp_path_factory):
    """Per seed: the drawn plan, the true offsets and the paths of its logs."""
    rig = ReferenceRig.default()
    folder = tmp_path_factory.mktemp("varied")
    specs, offsets, models, plans = [], {}, {}, {}
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        plan, model, _ = vary(BASE, MeasurementModel(), rng)
        plans[seed], models[seed] = plan, model
        offsets[seed] = {setup: {f"runner{i}": float(rng.uniform(-model.torque_offset_max,
                                                                  model.torque_offset_max))
                                 for i in (1, 2)} for setup in ("hydraulic", "emulator")}
        specs += [(seed, s) for s in (_friction_logs(rig, plan, DT)[0],
                                      _coastdown_logs(rig, plan, DT)[0],
                                      *torquestep_logs(rig, plan, DT))]
    runs, cols = [], []
    for _, spec in specs:
        cols.append([len(runs), len(runs) + 1])
        runs += spec.runs
    sim = simulate(runs, dt=DT, substeps=4, stop_width=rig.stop_width, torque_limit=235.0,
                   feedback_noise=0.01, rng=np.random.default_rng(0))
    out: dict[int, dict] = {s: {"plan": plans[s], "offsets": offsets[s]} for s in SEEDS}
    for k, ((seed, spec), c) in enumerate(zip(specs, cols, strict=True)):
        log = measure_log(spec, sim, c, offsets[seed][spec.setup], models[seed],
                          np.random.default_rng(1000 + k), True, rig.stop_width)
        path = folder / f"s{seed}_{spec.name}"
        write_table(log.frame, path)
        out[seed][spec.name.split(".")[0].rsplit("_", 1)[0] if spec.name.startswith(
            "coastdown") else spec.name.split(".")[0]] = path
    return rig, out, folder


def test_truth_recovered_over_20_seeds(varied):
    rig, out, folder = varied
    worst = {"alpha": 0.0, "beta": 0.0, "offset": 0.0, "J": 0.0, "J_steps": 0.0, "J_emu": 0.0}
    styles = set()
    for seed in SEEDS:
        d = out[seed]
        styles |= {s for pair in d["plan"].release_styles for s in pair[:1]}
        frag = folder / f"s{seed}_friction.h5"
        fr = fit_friction([d["friction_hydraulic"]], setup="hydraulic", output=frag)
        inert = identify_inertia([d["coastdown_hydraulic"]], friction=[frag], setup="hydraulic",
                                 output=folder / f"s{seed}_inertia.h5",
                                 torque_steps=[d["torquestep_hydraulic"]])
        emu = identify_inertia([], friction=[], setup="emulator",
                               output=folder / f"s{seed}_inertia_emu.h5",
                               torque_steps=[d["torquestep_emulator"]])
        for i in (1, 2):
            r = f"runner{i}"
            tr = rig.hydraulic[i - 1]
            e = {"alpha": fr[r]["alpha"] / tr.friction.alpha - 1.0,
                 "beta": fr[r]["beta"] / tr.friction.beta - 1.0,
                 "offset": fr[r]["offset"] - d["offsets"]["hydraulic"][r],
                 "J": inert[r]["J"] / tr.inertia - 1.0,
                 "J_steps": inert[r]["J_steps"] / tr.inertia - 1.0,
                 "J_emu": emu[r]["J"] / rig.emulator[i - 1].inertia - 1.0}
            for k, v in e.items():
                worst[k] = max(worst[k], abs(v))
            where = (seed, r, e)
            assert abs(e["alpha"]) < 0.005 and abs(e["beta"]) < 0.005, where
            assert abs(e["offset"]) < 0.01, where
            assert abs(e["J"]) < 0.005 and abs(e["J_steps"]) < 0.005, where
            assert abs(e["J_emu"]) < 0.005, where
            assert emu[r]["method"] == "torque_steps" and emu[r]["n_steps"] >= 6, where
    assert styles == {"drop", "ramp"}         # both release styles were drawn and recovered
    print("worst errors over 20 seeds:", {k: f"{v:.3g}" for k, v in worst.items()})


def test_cross_check_flags_a_wrong_friction_model(varied, tmp_path):
    """β 5 % too high (e.g. the sensor offset left in it) makes eq. (11) J ≈ 3–4 % high; the
    torque steps do not depend on the friction and flag the disagreement."""
    import h5py

    _, out, folder = varied
    d = out[1]
    frag = folder / "s1_friction.h5"
    if not frag.exists():
        fit_friction([d["friction_hydraulic"]], setup="hydraulic", output=frag)
    bad = tmp_path / "bad_friction.h5"
    bad.write_bytes(frag.read_bytes())
    with h5py.File(bad, "r+") as h:
        for r in ("runner1", "runner2"):
            h[f"/friction/hydraulic/{r}"].attrs["beta"] *= 1.05
    res = identify_inertia([d["coastdown_hydraulic"]], friction=[bad], setup="hydraulic",
                           output=tmp_path / "inertia.h5",
                           torque_steps=[d["torquestep_hydraulic"]], accept_poor_fit=True)
    for r in ("runner1", "runner2"):
        assert res[r]["J"] > 1.02 * res[r]["J_steps"]
        assert any("torque steps' J" in w for w in res[r]["warnings"]), res[r]["warnings"]

