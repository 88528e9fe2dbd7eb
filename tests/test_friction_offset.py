"""``fit-friction --offset``: the torque sensor's zero offset, estimated, reported and kept out of β.

Staircases are made here (exact speed profile, encoder counts of its angle, the torque
``α·ω + β·sign(ω) + J·dω/dt + offset + white noise``), over 20 seeds with drawn coefficients,
offsets up to ±0.08 N·m (the synthetic rig's bound), 10–14 plateaus from 5.24 rad/s to
120–157 rad/s and a standstill of 6 s at the start (the drive off: the sensor reads its offset
and noise only).
Tolerances: a plateau of ~2 s holds ~2000 samples of 0.2 N·m noise, σ_mean ≈ 0.005 N·m; with
10–28 plateaus β's standard error is ≈ 0.002–0.003 N·m, and the 5.5 s of standstill used give
the offset to 0.2/√5500 ≈ 0.003 N·m; the issue's 0.01 N·m and 0.5 % (≥ 0.0075 N·m of
β ≥ 1.5 N·m) are ≥ 2.5–3 of those standard errors, so 20 seeds pass with a correct estimator
and fail with β carrying the offset (a bias of up to 0.08 N·m).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.commands.fit_friction import parse_offset, standstill_zero
from rptcal.errors import InputError
from rptcal.io.fragment import read_fragment

DT = 1e-3
QUANTUM = 2 * np.pi / (4096 * DT)


def staircase(seed, *, both, still=6.0):
    rng = np.random.default_rng(seed)
    alpha, beta = rng.uniform(0.01, 0.03), rng.uniform(1.5, 3.6)
    J, offset = rng.uniform(0.4, 1.2), rng.uniform(-0.08, 0.08)
    n_lv = int(rng.integers(10, 15))
    levels = np.linspace(5.24, rng.uniform(120.0, 157.0), n_lv)
    levels = np.concatenate([levels, -levels]) if both else levels
    parts, w_now = [np.zeros(int(still / DT))], 0.0
    for level in levels:
        n = int(0.5 / DT)
        x = np.arange(n) / n
        parts += [w_now + (level - w_now) * 0.5 * (1 - np.cos(np.pi * x)),
                  np.full(int(2.5 / DT), level)]
        w_now = level
    w = np.concatenate(parts)
    counts = np.floor((np.cumsum(w) * DT + 0.3) * 4096 / (2 * np.pi))
    omega = np.diff(counts, prepend=counts[0]) * QUANTUM
    tau = (alpha * w + beta * np.sign(w) + J * np.gradient(w, DT) + offset
           + rng.normal(0, 0.2, w.size))
    frame = pd.DataFrame({"t": np.arange(w.size) * DT, "omega1": omega,
                          "tau1": np.round(tau, 2)})
    return frame, alpha, beta, offset


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("both", [False, True])
def test_offset_recovered_and_kept_out_of_beta(tmp_path, both):
    errs = []
    for seed in range(20):
        frame, alpha, beta, offset = staircase(seed, both=both)
        log = tmp_path / f"s{seed}.parquet"
        frame.to_parquet(log)
        out = tmp_path / f"f{seed}.h5"
        res = run("fit-friction", log, "--setup", "hydraulic", "-o", out, "--json")
        assert res.exit_code == 0, res.stderr
        r = json.loads(res.stdout)["runner1"]
        assert r["offset_source"] == ("plateaus in both directions" if both else
                                      "standstill (5.5 s)"), r["offset_source"]
        assert r["offset"] == pytest.approx(offset, abs=0.01)
        assert r["beta"] == pytest.approx(beta, rel=0.005)
        assert r["alpha"] == pytest.approx(alpha, rel=0.005)
        assert 0.0 < r["offset_std"] < 0.01
        node = read_fragment(out, kind="friction").group("/friction/hydraulic/runner1")
        assert node.attrs["offset"] == r["offset"] and node.attrs["offset_std"] > 0
        errs.append(r["offset"] - offset)
    # the reported standard errors are honest: the errors' RMS over 20 seeds is of their size
    print(f"offset errors RMS {np.sqrt(np.mean(np.square(errs))):.4f} N·m")


def test_offset_none_and_given(tmp_path):
    frame, alpha, beta, offset = staircase(3, both=False)
    log = tmp_path / "s.parquet"
    frame.to_parquet(log)
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "a.h5", "--json",
              "--offset", "none")
    r = json.loads(res.stdout)["runner1"]
    assert r["offset_source"] == "none"
    assert r["beta"] == pytest.approx(beta + offset, abs=0.01)   # β carries the offset
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "b.h5", "--json",
              "--offset", f"{offset:.6f}")
    r = json.loads(res.stdout)["runner1"]
    assert r["offset_source"] == "given (--offset)"
    assert r["beta"] == pytest.approx(beta, rel=0.005)
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "c.h5",
              "--offset", "zero")
    assert res.exit_code == 1 and "error: --offset 'zero'" in res.stderr


def test_no_zero_reference_is_a_warning(tmp_path):
    frame, *_ = staircase(5, both=False, still=0.5)
    log = tmp_path / "s.parquet"
    frame.to_parquet(log)
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "a.h5", "--json")
    assert res.exit_code == 0
    assert "warning:" in res.stderr and "beta includes its offset" in res.stderr
    r = json.loads(res.stdout)["runner1"]
    assert any("beta includes its offset" in w for w in r["warnings"])


def test_parse_offset_and_standstill_edge_cases():
    assert parse_offset("AUTO") == "auto" and parse_offset(" none") == "none"
    assert parse_offset("-0.05") == -0.05 and parse_offset(0.1) == 0.1
    for bad in ("nan", "x", "inf"):
        with pytest.raises(InputError):
            parse_offset(bad)
    t = np.arange(0, 10, DT)
    assert standstill_zero(t, np.ones_like(t), np.zeros_like(t)) is None
    z = standstill_zero(t, np.zeros_like(t), np.full(t.size, 0.03))
    assert z[0] == pytest.approx(0.03) and z[2] == pytest.approx(9.5, abs=0.01)


def test_few_plateaus_marginal_and_bad_fit_gate(tmp_path):
    # 3 close plateaus: few, covering little speed range, β poorly separated from α
    rng = np.random.default_rng(0)
    w = np.concatenate([np.full(3000, v) for v in (40.0, 42.0, 44.0)])
    counts = np.floor((np.cumsum(w) * DT) * 4096 / (2 * np.pi))
    omega = np.diff(counts, prepend=counts[0] - 40 * DT * 4096 / (2 * np.pi)) * QUANTUM
    tau = 0.02 * w + 2.0 + rng.normal(0, 2.0, w.size)
    log = tmp_path / "few.parquet"
    pd.DataFrame({"t": np.arange(w.size) * DT, "omega1": omega, "tau1": tau}).to_parquet(log)
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "a.h5",
              "--min-duration", "0.5", "--settle", "0.2")
    assert res.exit_code == 1 and res.stdout == ""
    line = [x for x in res.stderr.splitlines() if x.startswith("error:")]
    assert len(line) == 1 and "poor friction fit" in line[0] and str(log) in line[0]
    assert not (tmp_path / "a.h5").exists()
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "a.h5",
              "--min-duration", "0.5", "--settle", "0.2", "--accept-poor-fit", "--json")
    assert res.exit_code == 0, res.stderr
    r = json.loads(res.stdout)["runner1"]
    assert any("bad friction fit" in x for x in r["warnings"])
    node = read_fragment(tmp_path / "a.h5", kind="friction").group("/friction/hydraulic/runner1")
    assert any("only 3 plateaus" in x for x in node.attrs["warnings"])


def _rest_log(path, offset, seed, seconds=8.0):
    """A coast-down's tail: standstill with the AF-PMSM off, the sensor reading offset + noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds / DT)
    pd.DataFrame({"t": np.arange(n) * DT, "omega1": np.zeros(n),
                  "tau1": np.round(offset + rng.normal(0, 0.2, n), 2)}).to_parquet(path)


def test_offset_from_other_logs_standstill(tmp_path):
    """A one-way staircase without a standstill (the shipped hydraulic case) gets its zero from
    the coast-downs' rest (--offset-from): over 20 seeds the offset within the issue's 0.01 N·m
    (7.5 s of rest in two logs: standard error 0.2/√7500 ≈ 0.0023 N·m), β within 0.5 %."""
    for seed in range(20):
        frame, alpha, beta, offset = staircase(100 + seed, both=False, still=0.5)
        log = tmp_path / f"s{seed}.parquet"
        frame.to_parquet(log)
        rest = [tmp_path / f"rest{seed}_{k}.parquet" for k in (1, 2)]
        for k, p in enumerate(rest):
            _rest_log(p, offset, 1000 * seed + k, seconds=4.25)
        res = run("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / f"f{seed}.h5",
                  "--json", "--offset-from", rest[0], "--offset-from", rest[1])
        assert res.exit_code == 0, res.stderr
        r = json.loads(res.stdout)["runner1"]
        assert r["offset_source"].startswith("standstill"), r
        assert r["offset"] == pytest.approx(offset, abs=0.01)
        assert r["beta"] == pytest.approx(beta, rel=0.005)
        assert "beta includes its offset" not in res.stderr


def test_offset_from_the_shipped_coastdowns(datasets_dir, truth, tmp_path):
    rest = [datasets_dir / f"coastdown_hydraulic_{k}.parquet" for k in (1, 2, 3)]
    args = [a for p in rest for a in ("--offset-from", p)]
    res = run("fit-friction", datasets_dir / "friction_hydraulic.parquet", "--setup",
              "hydraulic", "-o", tmp_path / "f.h5", "--json", *args)
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    for r in ("runner1", "runner2"):
        true_offset = truth["measurement"]["torque_offsets"]["hydraulic"][r]
        assert out[r]["offset"] == pytest.approx(true_offset, abs=0.01)
        assert out[r]["beta"] == pytest.approx(truth["friction"]["hydraulic"][r]["beta"],
                                               rel=0.005)


def test_offset_from_bad_uses(tmp_path):
    frame, *_ = staircase(7, both=False, still=0.5)
    log = tmp_path / "s.parquet"
    frame.to_parquet(log)
    out = tmp_path / "a.h5"
    # a log without a standstill: one line naming it, no output
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", out, "--offset-from", log)
    assert res.exit_code == 1
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "s.parquet: --offset-from: no standstill" in last
    assert sum(line.startswith("error") for line in res.stderr.splitlines()) == 1
    assert "Traceback" not in res.stderr and not out.exists()
    # with a given offset, or in the emulator setup, it has no meaning
    for extra in (["--setup", "hydraulic", "--offset", "0.01"], ["--setup", "emulator",
                                                                  "--component", "im"]):
        res = run("fit-friction", log, *extra, "-o", out, "--offset-from", log)
        assert res.exit_code == 1 and "--offset-from applies to" in res.stderr
        assert not out.exists()
