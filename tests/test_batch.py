"""Batch steps (issue #18 item 4): N emulators, or N closed-loop runs, in one kernel call must give
the numbers of their members run one at a time, bit for bit; and the packing cache of a series of
runs must give the buffers that packing afresh gives."""

from __future__ import annotations

import dataclasses
import importlib
import math

import numpy as np
import pytest
from test_runtime_helpers import short_scenario, truth_params, truth_plant

from rptcal.errors import InputError
from rptcal.runtime import Emulator, EmulatorRig, SpeedController
from rptcal.runtime.batch import STEP_OUTPUTS, EmulatorBatch, run_loops, simulate_batch
from rptcal.sweep.table import flatten_summary

sim = importlib.import_module("rptcal.runtime.simulate")


@pytest.fixture(scope="module")
def params(truth):
    return truth_params(truth, "pump", 5.0)


@pytest.fixture(scope="module")
def plant(truth):
    return truth_plant(truth)


def _members(params):
    return [Emulator(params), Emulator(params, observer_bandwidth=8.0),
            Emulator(params, estimator="derivative", derivative_filter=0.01),
            Emulator(params, encoder_ppr=256, lambda_fault_time=0.05)]


def test_emulator_batch_gives_the_setpoints_of_separate_emulators(params):
    singles = _members(params)
    batch = EmulatorBatch(_members(params))
    assert len(batch) == 4
    rng = np.random.default_rng(11)
    released = False
    for k in range(400):
        w1 = 120.0 + 0.4 * rng.standard_normal(4) - 0.01 * k
        w2 = 114.0 + 0.4 * rng.standard_normal(4)
        kw = {}
        if 100 <= k < 250:                     # shaft torques for a while (and angles later)
            kw = {"tau_shaft1": -95.0 + rng.standard_normal(4),
                  "tau_shaft2": -60.0 + rng.standard_normal(4)}
        if k >= 250:
            kw = {"theta1": 0.12 * k + 1e-3 * rng.standard_normal(4),
                  "theta2": 0.11 * k + 1e-3 * rng.standard_normal(4)}
        if k == 320:
            w1[2] = math.nan                   # a non-finite input: member 2 trips
        if k == 300:
            batch.release([1])
            singles[1].release()
            released = True
        set1, set2, fault = batch.step(w1, w2, **kw)
        for i, emu in enumerate(singles):
            s1, s2, state = emu.step(w1[i], w2[i], **{n: v[i] for n, v in kw.items()})
            assert (set1[i], set2[i], fault[i]) == (s1, s2, state.fault), (k, i)
            assert batch.outputs[i, STEP_OUTPUTS.index("Q")] == state.Q
            assert batch.outputs[i, STEP_OUTPUTS.index("tau_h1")] == state.tau_h1
            assert bool(batch.outputs[i, STEP_OUTPUTS.index("inside")]) == state.inside
    assert released
    assert list(batch.fault) == [e.fault for e in singles]
    assert batch.fault[2] != 0 and batch.fault[0] == 0     # the trip is member 2's alone
    assert np.all(np.isfinite(set1)) and np.all(np.abs(set1) <= params.rig.limits.torque_max)


def test_emulator_batch_reset_and_bad_input(params):
    batch = EmulatorBatch([Emulator(params), Emulator(params)])
    ok = batch.reset([120.0, 120.0], [114.0, 1.0e6], bumpless=True)
    assert ok.tolist() == [True, False]
    with pytest.raises(InputError, match="'omega1' has shape"):
        batch.step([120.0, 121.0, 122.0], [114.0, 114.0])
    with pytest.raises(InputError, match="at least one"):
        EmulatorBatch([])


def _cases(params, plant):
    base = short_scenario("pump", duration=2.0, release_at=1.5)
    gains = [(6.0, 120.0), (8.0, 150.0), (12.0, 200.0)]
    cases = [(dataclasses.replace(base, pmsm=(SpeedController(kp, ki, 200.0), base.pmsm[1])),
              params, plant) for kp, ki in gains]
    # one more with a trip instead of the release, and other runner-2 gains
    trip = dataclasses.replace(base, release_at=None, trip_at=1.2,
                               pmsm=(base.pmsm[0], SpeedController(25.0, 100.0, 200.0)))
    return cases + [(trip, params, plant)]


def test_batched_closed_loop_equals_simulate_bit_for_bit(params, plant):
    cases = _cases(params, plant)
    batched = simulate_batch(cases, pack_cache={})
    singles = [sim.simulate(*c, progress=False) for c in cases]
    for a, b in zip(singles, batched, strict=True):
        assert set(a.data) == set(b.data)
        for name in a.data:
            np.testing.assert_array_equal(a.data[name], b.data[name], err_msg=name)
        sa = flatten_summary(a.summary())
        sb = flatten_summary(b.summary())
        sa = {k: v for k, v in sa.items() if not k.startswith("timing.")}
        assert sa == {k: v for k, v in sb.items() if not k.startswith("timing.")}
    # the gains change the response (the batch did not run one case four times)
    assert not np.array_equal(singles[0]["omega1"], singles[2]["omega1"])
    assert singles[3]["tau_m1"][-1] == 0.0 and singles[0]["tau_m1"][-1] == 0.0


def test_batch_needs_one_time_base(params, plant):
    cases = _cases(params, plant)[:2]
    longer = (dataclasses.replace(cases[1][0], duration=2.5), params, plant)
    setups = [sim.prepare_loop(*c) for c in (cases[0], longer)]
    with pytest.raises(InputError, match="one time base"):
        run_loops(setups)


def test_packing_cache_gives_the_buffers_of_packing_afresh(params, plant):
    cases = _cases(params, plant)
    cache: dict = {}
    for c in cases + cases:                      # misses, then hits
        fresh = sim.prepare_loop(*c)
        cached = sim.prepare_loop(*c, pack_cache=cache)
        np.testing.assert_array_equal(np.asarray(fresh.P), np.asarray(cached.P))
        np.testing.assert_array_equal(np.asarray(fresh.S), np.asarray(cached.S))
    # another plant object (a different drive lag) is packed anew, not taken from the cache
    other = EmulatorRig(**{**plant.__dict__, "drive_lag": 8e-3})
    c = (cases[0][0], params, other)
    np.testing.assert_array_equal(np.asarray(sim.prepare_loop(*c).P),
                                  np.asarray(sim.prepare_loop(*c, pack_cache=cache).P))
    assert not np.array_equal(np.asarray(sim.prepare_loop(*c).P),
                              np.asarray(sim.prepare_loop(*cases[0]).P))
    # a run does not write into the cached buffer
    run = sim.simulate(*cases[0], progress=False, pack_cache=cache)
    again = sim.simulate(*cases[0], progress=False, pack_cache=cache)
    np.testing.assert_array_equal(run["omega1"], again["omega1"])


def test_emulator_options_of_members_may_differ(params):
    """A batch of members with other options steps each with its own options (the derivative
    estimator and the observer give different setpoints after a speed change)."""
    batch = EmulatorBatch([Emulator(params), Emulator(params, estimator="derivative")])
    batch.reset([120.0, 120.0], [114.0, 114.0], bumpless=True)
    for k in range(50):
        set1, _, _ = batch.step([120.0 + 0.05 * k] * 2, [114.0] * 2)
    assert set1[0] != set1[1]
