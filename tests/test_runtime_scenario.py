"""Scenario files of ``rptcal emulate`` (SPEC §6): parsing, checks, profiles, shipped scenarios."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_runtime_helpers import scenario_text, truth_tables

from rptcal.errors import ConfigError
from rptcal.rig import Rig
from rptcal.runtime import HydraulicSystem, load_scenario
from rptcal.runtime.scenario import scenario_from_dict

SHIPPED = ("pump", "turbine")


def _write(tmp_path, text: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_parse_and_stay_inside_the_stability_limits(datasets_dir, truth, name):
    sc = load_scenario(datasets_dir / "scenarios" / f"{name}.toml")
    assert sc.mode == name and sc.release_at == 15.0 and sc.duration == 20.0
    assert sc.dt == 1e-3 and sc.n_steps == 20001
    sc.check_rig(Rig())
    system = HydraulicSystem(Rig(), sc.mode, sc.fallhead, truth_tables(truth)[sc.mode])
    for pt in sc.profile:
        q = system.steady_flow(pt.omega1, pt.omega2)       # raises if outside the limits
        lo, hi = system.flow_limits(pt.omega1, pt.omega2)
        # at least 5 % of the flow from either limit, so that the step transients stay inside
        assert min(q - lo, hi - q) > 0.05 * q
    if name == "turbine":
        # only ω1 changes (paper Fig. 9b)
        assert len({pt.omega2 for pt in sc.profile}) == 1
        assert len({pt.omega1 for pt in sc.profile}) > 1


def test_profile_steps_and_ramps(tmp_path):
    text = scenario_text("pump") + """
[[profile]]
t = 2.0
omega1 = 130.0
omega2 = 123.5
interp = "ramp"
"""
    sc = load_scenario(_write(tmp_path, text))
    t = np.array([0.0, 0.999, 1.0, 1.5, 2.0, 2.5, 3.0])
    w1, w2 = sc.reference(t)
    # step at 1 s to 110; ramp from (1 s, 110) to (2 s, 130); then held
    np.testing.assert_allclose(w1, [120, 120, 110, 120, 130, 130, 130])
    np.testing.assert_allclose(w2, [114, 114, 104.5, 114, 123.5, 123.5, 123.5])
    # the constant segments skip the ramp and end at the release (2 s here)
    assert sc.constant_segments() == [(0.0, 1.0)]
    assert sc.steady_windows() == [(0.5, 1.0)]


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 6), data=st.data())
def test_reference_passes_through_the_points(n, data):
    times = sorted(set(data.draw(st.lists(st.floats(0.01, 9.9), min_size=n - 1,
                                          max_size=n - 1))))
    times = [0.0, *times]
    pts = [{"t": t, "omega1": data.draw(st.floats(1.0, 160.0)),
            "omega2": data.draw(st.floats(1.0, 160.0)),
            "interp": data.draw(st.sampled_from(["step", "ramp"]))} for t in times]
    doc = {"mode": "pump", "fallhead": 5.0, "duration": 10.0, "profile": pts,
           "pmsm1": {"kp": 1.0, "ki": 1.0, "torque_max": 100.0},
           "pmsm2": {"kp": 1.0, "ki": 1.0, "torque_max": 100.0}}
    sc = scenario_from_dict(doc)
    w1, w2 = sc.reference(np.array(times))
    np.testing.assert_allclose(w1, [p["omega1"] for p in pts], rtol=1e-12)
    np.testing.assert_allclose(w2, [p["omega2"] for p in pts], rtol=1e-12)
    # between two points the reference stays between their values
    t = np.linspace(0.0, 10.0, 501)
    r1, _ = sc.reference(t)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        sel = (t >= a["t"]) & (t < b["t"])
        lo, hi = sorted((a["omega1"], b["omega1"]))
        assert np.all((r1[sel] >= lo - 1e-9) & (r1[sel] <= hi + 1e-9))


_BASE = scenario_text("pump")


@pytest.mark.parametrize(("old", "new", "message"), [
    ("fallhead = 5.0", "falhead = 5.0", "unknown key 'falhead' (did you mean 'fallhead'?)"),
    ("encoder_ppr = 0", "encoder_pp = 0",
     "unknown key 'plant.encoder_pp' (did you mean 'plant.encoder_ppr'?)"),
    ("kp = 8.0", "kpp = 8.0", "unknown key 'pmsm1.kpp' (did you mean 'pmsm1.kp'?)"),
    ("omega1 = 110.0", "omega_1 = 110.0",
     "unknown key 'profile[2].omega_1' (did you mean 'profile[2].omega1'?)"),
    ('mode = "pump"', 'mode = "pmup"', "'mode' must be 'pump' or 'turbine', got 'pmup' "
                                       "(did you mean 'pump'?)"),
    ("fallhead = 5.0", "fallhead = -1.0", "'fallhead' = -1.0 is out of range (allowed: in "
                                          "(0, 1000] m)"),
    ("dt = 0.001", "dt = 0.5", "'dt' = 0.5 is out of range (allowed: in [1e-06, 0.1] s)"),
    ("release_at = 2.0", "release_at = 3.0", "'release_at' = 3 s must be before the end of the "
                                             "run (duration = 3 s)"),
    ("\nt = 1.0", "\nt = 0.0", "'profile[2].t' = 0 s must be after the previous point "
                             "(t = 0 s)"),
    ("\nt = 0.0", "\nt = 0.5", "'profile[1].t' = 0.5 s: the first profile point must be at "
                             "t = 0"),
    # speeds are signed (SPEC §7.1: reverse rotation, start from standstill); beyond ±1e4 rad/s
    ("omega1 = 110.0", "omega1 = -20000.0", "'profile[2].omega1' = -20000.0 is out of range"),
    ("torque_max = 200.0", "torque_max = 0.0", "'pmsm1.torque_max' = 0.0 is out of range"),
    ("encoder_ppr = 0", "encoder_ppr = 10.5", "'plant.encoder_ppr' must be a whole number"),
    ("drive_lag = 0.004", 'drive_lag = "fast"', "'plant.drive_lag' must be a number, got 'fast'"),
    ("[pmsm2]", "[pmsm3]", "unknown key 'pmsm3' (did you mean 'pmsm2'?)"),
    ('mode = "pump"\n', "", "missing key 'mode'"),
    ("fallhead = 5.0", "fallhead = ", "TOML syntax error"),
])
def test_scenario_errors_are_one_line_naming_file_and_key(tmp_path, old, new, message):
    assert old in _BASE
    path = _write(tmp_path, _BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert "\n" not in text and text.startswith(f"{path}: ")
    assert message in text


def test_missing_scenario_and_speed_above_the_rig_limit(tmp_path):
    with pytest.raises(ConfigError, match=re.escape(f"{tmp_path / 'nope.toml'}: file not found")):
        load_scenario(tmp_path / "nope.toml")
    sc = load_scenario(_write(tmp_path, _BASE.replace("omega1 = 110.0", "omega1 = 170.0")))
    with pytest.raises(ConfigError, match=r"'profile\[2\]\.omega1' = 170 rad/s exceeds the rig's "
                                          r"omega_max = 165 rad/s"):
        sc.check_rig(Rig())


def test_scenario_to_dict_round_trips(tmp_path):
    sc = load_scenario(_write(tmp_path, _BASE))
    back = scenario_from_dict(sc.to_dict(), source=sc.source)
    assert back == sc


def test_trip_at_zeroes_the_pmsm_torque_and_the_water_keeps_acting(truth):
    """A load rejection (turbine, trip at 1 s): from the trip on τ_m = 0 in both setups, τ_h
    does not vanish, both drivetrains accelerate, the setpoints stay finite and within limits."""
    import dataclasses

    import numpy as np
    from test_runtime_helpers import short_scenario, truth_params, truth_plant

    from rptcal.runtime import simulate

    sc = dataclasses.replace(short_scenario("turbine", duration=1.4, release_at=None),
                             trip_at=1.2)
    params = truth_params(truth, "turbine", sc.fallhead, reference="airgap")
    run = simulate(sc, params, truth_plant(truth, reference="airgap"), progress=False)
    t = run["t"]
    after = t >= 1.2
    assert np.all(run["tau_m1"][after] == 0.0) and np.all(run["tau_m2"][after] == 0.0)
    assert np.all(run["tau_m1"][~after][-10:] != 0.0)
    assert np.all(run["tau_h1"][after] > 0.0)                   # the water still drives
    for w in ("omega1", "omega1_ref_model"):
        assert run[w][-1] > run[w][t.searchsorted(1.2)] + 1.0      # runaway begins
    lim = params.rig.limits.torque_max
    assert np.all(np.isfinite(run["tau_set1"])) and np.all(np.abs(run["tau_set1"]) <= lim)


@pytest.mark.parametrize("line,message", [
    ("trip_at = 25.0", "'trip_at' = 25.0 is out of range"),
    ("trip_at = 20.0", "'trip_at' = 20 s must be before the end of the run"),
    ("trip_at = -1.0", "'trip_at' = -1.0 is out of range"),
    ("trip_at = 16.0", "'trip_at' = 16 s must be before 'release_at' = 15 s"),
])
def test_bad_trip_at_names_the_key(datasets_dir, tmp_path, line, message):
    from rptcal.errors import ConfigError
    from rptcal.runtime.scenario import load_scenario

    text = (datasets_dir / "scenarios" / "pump.toml").read_text()
    bad = tmp_path / "s.toml"
    bad.write_text(text.replace("release_at = 15.0", f"release_at = 15.0\n{line}", 1))
    with pytest.raises(ConfigError) as exc:
        load_scenario(bad)
    assert str(exc.value).startswith(f"{bad}: ") and message in str(exc.value)
