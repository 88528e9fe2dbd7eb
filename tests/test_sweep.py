"""``rptcal sweep`` (SPEC §7.3): grid and Monte-Carlo sets, the local pool against a Dask
``LocalCluster``, failed runs as rows, and the one-line errors of a bad sweep file."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from test_runtime_helpers import scenario_text, truth_bundle
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.sweep import flatten_summary, load_sweep, run_specs


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def bundle(truth, tmp_path_factory):
    return truth_bundle(tmp_path_factory.mktemp("sweep_bundle"), truth, "shaft")


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    """A 0.5 s pump-mode case: one speed step at 0.2 s, the release at 0.35 s."""
    p = tmp_path_factory.mktemp("sweep_scenario") / "short.toml"
    text = scenario_text("pump", duration=0.5, release_at=0.35).replace("t = 1.0", "t = 0.2")
    p.write_text(text)
    return p


def write_sweep(tmp_path, bundle, scenario, body: str, name: str = "sweep.toml"):
    p = tmp_path / name
    p.write_text(f'bundle = "{bundle}"\nscenario = "{scenario.name}"\n' + body)
    (tmp_path / scenario.name).write_text(scenario.read_text())   # relative to the sweep file
    return p


GRID = """
[grid]
"pmsm1.kp" = [5.0, 10.0]
fallhead = [5.0, 40.0]        # 40 m: no steady flow at the start speeds, a failed run
"""


def _numeric_equal(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        if c.startswith("timing.") and c != "timing.steps":
            continue                                # wall times differ from run to run
        if a[c].dtype.kind in "fiub":
            np.testing.assert_array_equal(a[c].to_numpy(float), b[c].to_numpy(float), err_msg=c)
        else:
            assert a[c].tolist() == b[c].tolist(), c


def test_grid_on_the_pool_and_on_dask_gives_the_same_rows(bundle, scenario, tmp_path):
    distributed = pytest.importorskip("distributed")
    sweep = write_sweep(tmp_path, bundle, scenario, GRID)
    pool_out = tmp_path / "pool.parquet"
    res = invoke("sweep", sweep, "-o", pool_out, "--jobs", 2, "--json",
                 "--plot", tmp_path / "pool.png")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["output"] == str(pool_out) and summary["runs"] == 4
    assert summary["failed"] == 2 and summary["seconds"] > 0
    assert summary["rows_per_second"] == pytest.approx(4 / summary["seconds"])
    assert (tmp_path / "pool.png").stat().st_size > 0

    pool = pd.read_parquet(pool_out)
    # one row per run in run order: the inputs, status, error, then the measures
    assert pool["run"].tolist() == [0, 1, 2, 3]
    assert list(pool.columns[:5]) == ["run", "pmsm1.kp", "fallhead", "status", "error"]
    assert pool["pmsm1.kp"].tolist() == [5.0, 5.0, 10.0, 10.0]      # the last key fastest
    assert pool["fallhead"].tolist() == [5.0, 40.0, 5.0, 40.0]
    assert pool["status"].tolist() == ["ok", "failed", "ok", "failed"]
    failed = pool[pool["status"] == "failed"]
    assert all("no steady flow" in e and "\n" not in e for e in failed["error"])
    assert failed["tracking.omega1.rms"].isna().all()
    ok = pool[pool["status"] == "ok"]
    assert (ok["error"] == "").all()
    for c in ("tracking.before_release.omega1.rms", "inertia.runner1.J_seen",
              "fidelity.worst_overshoot_gap", "fidelity.worst_added_ripple",
              "fidelity.steps[1].overshoot_gap", "timing.us_per_step", "fault.code"):
        assert c in pool.columns and ok[c].notna().all(), c
    # the gain changes the step response
    assert ok["fidelity.steps[1].overshoot"].iloc[0] != ok["fidelity.steps[1].overshoot"].iloc[1]
    meta = json.loads(__import__("pyarrow.parquet", fromlist=["x"]).read_schema(pool_out)
                      .metadata[b"rptcal"])
    assert meta["grid"] == {"pmsm1.kp": [5.0, 10.0], "fallhead": [5.0, 40.0]}

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask_out = tmp_path / "dask.parquet"
        res = invoke("sweep", sweep, "-o", dask_out, "--scheduler", cluster.scheduler_address,
                     "--json")
        assert res.exit_code == 0, res.stderr
        assert json.loads(res.stdout)["scheduler"] == cluster.scheduler_address
    _numeric_equal(pool, pd.read_parquet(dask_out))


def test_monte_carlo_draws_the_emulator_and_keeps_the_plant(bundle, scenario, tmp_path,
                                                            datasets_dir):
    body = f"""
plant = "{datasets_dir / 'plant.toml'}"
[monte_carlo]
n = 3
seed = 7
[monte_carlo.std]
J_a = 0.06
J_b = [0.01, 0.0]
alpha = 0.001
"""
    sweep = write_sweep(tmp_path, bundle, scenario, body)
    sw = load_sweep(sweep)
    a, b = run_specs(sw), run_specs(sw)
    assert [s["draw"] for s in a] == [s["draw"] for s in b]          # deterministic
    out = tmp_path / "mc.csv"
    res = invoke("sweep", sweep, "-o", out, "--jobs", 1, "--plot", tmp_path / "mc.png")
    assert res.exit_code == 0, res.stderr
    t = pd.read_csv(out)
    assert t["mc.draw"].tolist() == [0, 1, 2] and (t["status"] == "ok").all()
    assert t["mc.runner1.J_a"].nunique() == 3 and t["mc.runner2.J_b"].nunique() == 1
    assert t["mc.runner1.beta"].nunique() == 1            # the bundle's beta_std is 0
    # the emulated inertia follows the draw; the hydraulic setup (the truth) does not move. (The
    # 0.15 s coast-down of this short case reads J to a few per cent only, hence a J_a std of
    # 12 % of J_a, so that the draws stand out of that noise.)
    assert t["inertia.runner1.J_a"].nunique() == 1
    assert t["inertia.runner1.J_seen"].nunique() == 3
    rel = np.corrcoef(t["mc.runner1.J_a"], t["inertia.runner1.J_seen"])[0, 1]
    assert rel > 0.9
    assert (tmp_path / "mc.png").stat().st_size > 0


def test_grid_keys_of_tables_and_profile_points(bundle, scenario, tmp_path):
    body = """
[grid]
"emulator.observer_bandwidth" = [8.0, 16.0]
"plant.derivative_filter" = [0.01]
"profile[2].omega1" = [105.0]
"""
    sw = load_sweep(write_sweep(tmp_path, bundle, scenario, body))
    specs = run_specs(sw)
    assert len(specs) == 2
    d = specs[1]["scenario_data"]
    assert d["emulator"]["observer_bandwidth"] == 16.0
    assert d["plant"]["derivative_filter"] == 0.01 and d["profile"][1]["omega1"] == 105.0
    assert specs[1]["inputs"] == {"emulator.observer_bandwidth": 16.0,
                                  "plant.derivative_filter": 0.01, "profile[2].omega1": 105.0}


def test_flatten_summary():
    flat = flatten_summary({"a": {"b": 1.5, "c": [{"d": 2}, {"d": None}]}, "s": "x",
                            "f": True, "n": None, "v": np.array([1.0, math.nan])})
    assert flat == {"a.b": 1.5, "a.c[1].d": 2, "f": True, "v[1]": 1.0,
                    "v[2]": pytest.approx(math.nan, nan_ok=True)}


@pytest.mark.parametrize(("body", "message"), [
    ('[grid]\n"pmsm1.kp" = [1.0]\n[montecarlo]\nn = 2\n',
     "unknown key 'montecarlo' (did you mean 'monte_carlo'?)"),
    ("[grid]\n", "[grid] is empty"),
    ('[grid]\n"pmsm1.kp" = []\n', "[grid] 'pmsm1.kp' is an empty list"),
    ('[grid]\n"pmsm1.kpp" = [1.0]\n', "[grid] 'pmsm1.kpp' is not a scenario key (did you mean "
     "'pmsm1.kp'?)"),
    ('[grid]\n"pmsm1.kp" = [-1.0]\n', "[grid] 'pmsm1.kp' = -1.0 gives an invalid scenario"),
    ("[monte_carlo]\nn = 2\n[monte_carlo.std]\nJ_a = -0.1\n",
     "'monte_carlo.std.J_a' = -0.1 is a negative uncertainty"),
    ("[monte_carlo]\nn = 2\ndtc_residual = -1.0\n",
     "'monte_carlo.dtc_residual' = -1.0 is a negative uncertainty"),
    ("", "nothing to sweep"),
])
def test_bad_sweep_file_fails_with_one_line_and_writes_nothing(bundle, scenario, tmp_path, body,
                                                              message):
    sweep = write_sweep(tmp_path, bundle, scenario, body)
    out = tmp_path / "t.parquet"
    res = invoke("sweep", sweep, "-o", out)
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {sweep}: "), res.stderr
    assert message in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("missing", ["bundle", "scenario"])
def test_missing_bundle_or_scenario(bundle, scenario, tmp_path, missing):
    sweep = tmp_path / "sweep.toml"
    b = tmp_path / "nope.h5" if missing == "bundle" else bundle
    s = "nope.toml" if missing == "scenario" else scenario
    sweep.write_text(f'bundle = "{b}"\nscenario = "{s}"\n[grid]\nfallhead = [5.0]\n')
    out = tmp_path / "t.parquet"
    res = invoke("sweep", sweep, "-o", out)
    assert res.exit_code == 1
    line = res.stderr.strip()
    assert line.startswith(f"error: {sweep}: '{missing}'") and "not found" in line, line
    assert not out.exists()


def test_bad_scheduler_address(bundle, scenario, tmp_path):
    sweep = write_sweep(tmp_path, bundle, scenario, "[grid]\nfallhead = [5.0]\n")
    res = invoke("sweep", sweep, "-o", tmp_path / "t.parquet", "--scheduler", "localhost")
    assert res.exit_code == 1 and "tcp://HOST:PORT" in res.stderr
    assert not (tmp_path / "t.parquet").exists()


# --- chunks and batches (issue #18: several runs per task, runs of a chunk advanced together) ---

def test_chunks_are_balanced_and_in_run_order():
    from rptcal.sweep.execute import MAX_CHUNK, chunks

    runs = list(range(10))
    parts = chunks(runs, 2)                   # four per worker: 8 chunks of 1 or 2 runs
    assert [len(p) for p in parts] == [2, 2, 1, 1, 1, 1, 1, 1]
    assert [r for p in parts for r in p] == runs
    assert chunks(runs[:3], 2) == [[0], [1], [2]]          # never an empty chunk
    assert chunks([], 4) == []
    many = chunks(list(range(1000)), 2)       # at most MAX_CHUNK runs each
    assert len(many) == 1000 // MAX_CHUNK and {len(p) for p in many} == {MAX_CHUNK}


def test_chunked_rows_equal_one_run_at_a_time(bundle, scenario, tmp_path):
    """run_sweep (chunks, the runs of a chunk batched) gives the rows of run_one for each run;
    a failing run in the middle of a chunk is a failed row and its neighbours are fine."""
    from rptcal.sweep import execute, rows_frame, run_sweep

    body = """
[grid]
fallhead = [5.0, 40.0, 4.0]          # the middle one fails: no steady flow at 40 m
"pmsm1.kp" = [5.0, 10.0]
"pmsm2.ki" = [100.0, 150.0]
"""
    sw = load_sweep(write_sweep(tmp_path, bundle, scenario, body))
    specs = run_specs(sw)
    singles = rows_frame([execute.run_one(s) for s in specs])
    rows = execute.run_chunk(specs)                 # all 12 in one task: batches of ≤ 8
    assert [r["run"] for r in rows] == list(range(12))
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["failed"] * 4 + ["ok"] * 4
    assert all("no steady flow" in r["error"] for r in rows[4:8])
    _numeric_equal(singles, rows_frame(rows))
    _numeric_equal(singles, rows_frame(run_sweep(sw, jobs=1, progress=False)))
    ok = singles[singles["status"] == "ok"]
    assert ok["fidelity.steps[1].overshoot"].nunique() == 8     # every run its own gains


def test_a_run_that_raises_inside_a_chunk_is_a_failed_row(bundle, scenario, tmp_path,
                                                         monkeypatch):
    from rptcal.sweep import execute

    sw = load_sweep(write_sweep(tmp_path, bundle, scenario, '[grid]\n"pmsm1.kp" = [5.0, 6.0, 7.0]\n'))
    specs = run_specs(sw)
    real = execute._measures
    calls = []

    def measures(run):                 # the summary of the second run breaks
        calls.append(1)
        if len(calls) == 2:
            raise ValueError("broken summary")
        return real(run)

    monkeypatch.setattr(execute, "_measures", measures)
    rows = execute.run_chunk(specs)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"] == "ValueError: broken summary"
    assert rows[0]["pmsm1.kp"] == 5.0 and rows[2]["tracking.omega1.rms"] > 0
