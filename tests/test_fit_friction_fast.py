"""fit-friction's fast paths (issue #18 item 5): the same plateaus, zero, hashes and errors.

The plateau means without a ``Plateau`` per plateau (:func:`rptcal.friction.friction_plateau_means`)
against the sample ranges and times of the log; the plateaus made by the detector against the
dataclass's own constructor; the standstill zero against a sample-by-sample reference; the
idle-priority hash against :mod:`hashlib`; the errors of a log that cannot be read.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest

from rptcal.commands.fit_friction import STANDSTILL_MIN, fit_friction, standstill_zero
from rptcal.console import set_quiet
from rptcal.errors import InputError
from rptcal.friction import friction_plateau_means, friction_plateaus
from rptcal.io.fragment import read_fragment
from rptcal.io.logs import read_log
from rptcal.plateaus import Plateau, find_plateaus, find_plateaus_with_stats
from rptcal.provenance import IDLE_NICE, file_sha256_idle


def staircase(seed: int = 0, dt: float = 1e-3):
    """A friction staircase with standstills, a gap, torque spikes and a missing value."""
    rng = np.random.default_rng(seed)
    levels = [0.0, 10.0, 20.0, 0.0, 30.0, 40.0, 0.0, 50.0]
    hold = 4.0
    t = np.arange(0.0, hold * len(levels), dt)
    omega = np.array(levels)[np.minimum((t // hold).astype(int), len(levels) - 1)]
    omega = np.where(omega == 0.0, 0.0, omega + rng.normal(0.0, 0.05, t.size))
    tau = 0.3 + 0.02 * omega + 0.5 * (omega > 0) + rng.normal(0.0, 0.01, t.size)
    tau[rng.integers(0, t.size, 20)] += 5.0
    tau[12345] = np.nan
    keep = np.ones(t.size, dtype=bool)
    keep[20000:20100] = False  # a gap of 0.1 s
    return t[keep], omega[keep], tau[keep]


def test_plateau_means_match_the_sample_ranges():
    t, w, y = staircase()
    for ww, yy in ((w, y), (w.astype(np.float32), y.astype(np.float32))):
        means = friction_plateau_means(t, ww, yy, omega_min=1.0)
        full, plats = friction_plateaus(t, ww, yy, omega_min=1.0)
        assert len(means) == len(plats) == 5
        for name in ("omega", "tau", "std", "duration", "n", "t_start", "t_stop"):
            a, b = getattr(means, name), getattr(full, name)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
        assert (means.n_rejected, means.n_slow) == (full.n_rejected, full.n_slow)
        # the times are those of the plateaus' first and last samples
        assert means.t_start.tolist() == [float(t[p.start]) for p in plats]
        assert means.t_stop.tolist() == [float(t[p.stop - 1]) for p in plats]
        assert np.array_equal(means.duration, means.t_stop - means.t_start)
        # and each mean speed lies within its plateau's samples
        for p, m in zip(plats, means.omega, strict=True):
            seg = np.asarray(ww[p.slice], dtype=float)
            assert np.nanmin(seg) <= m <= np.nanmax(seg)


def test_no_plateau_gives_empty_means():
    t = np.arange(0.0, 5.0, 1e-3)
    w = 10.0 * t  # a ramp: never steady
    means = friction_plateau_means(t, w, 0.1 * w)
    assert len(means) == 0 and means.t_start.dtype == np.float64
    assert friction_plateaus(t, w, 0.1 * w)[1] == []


def test_detected_plateaus_are_ordinary_plateaus():
    t, w, y = staircase(seed=3)
    for plats in (find_plateaus(t, w, min_tol=0.01),
                  find_plateaus_with_stats(t, (w, y))[0],
                  friction_plateaus(t, w, y)[1]):
        assert plats
        for p in plats:
            ref = Plateau(p.start, p.stop, p.t_start, p.t_stop)
            assert p == ref and hash(p) == hash(ref) and repr(p) == repr(ref)
            assert type(p.start) is int and type(p.t_start) is float
            assert p.t_start == t[p.start] and p.t_stop == t[p.stop - 1]
            assert len(p) == p.stop - p.start and p.duration == p.t_stop - p.t_start
            with pytest.raises(dataclasses.FrozenInstanceError):
                p.start = 0  # type: ignore[misc]


def reference_standstill_zero(t, omega, tau):
    """Standstill zero sample by sample (the rule of standstill_zero, without vectorising)."""
    means, used, n = [], 0.0, t.size
    i = 0
    while i < n:
        if omega[i] != 0:
            i += 1
            continue
        j = i
        while j + 1 < n and omega[j + 1] == 0:
            j += 1
        if j > i and t[j] - t[i] >= STANDSTILL_MIN:
            seg = [float(tau[k]) for k in range(i, j + 1)
                   if t[i] + 0.25 <= t[k] <= t[j] - 0.25 and math.isfinite(tau[k])]
            med = float(np.median(seg))
            mad = 1.4826 * float(np.median([abs(v - med) for v in seg])) + 1e-12
            seg = [v for v in seg if abs(v - med) <= 6.0 * mad]
            dt = float(np.median(np.diff(t[i:j + 1])))
            nb = max(1, round(0.1 / dt))
            k = len(seg) // nb
            if k >= 2:
                means.extend(math.fsum(seg[q * nb:(q + 1) * nb]) / nb for q in range(k))
                used += k * nb * dt
        i = j + 1
    if not means:
        return None
    m = np.array(means)
    return float(m.mean()), float(m.std(ddof=1) / math.sqrt(m.size)), used


def test_standstill_zero_against_a_sample_by_sample_reference():
    t, w, y = staircase(seed=5)
    w = w.copy()
    w[1000:1003] = 0.0   # short zero runs inside a plateau are no standstill
    w[5000] = 0.0
    got = standstill_zero(t, w, y)
    ref = reference_standstill_zero(t, w, y)
    assert got is not None and ref is not None
    assert got[0] == pytest.approx(ref[0], rel=1e-12, abs=1e-12)
    assert got[1] == pytest.approx(ref[1], rel=1e-9)
    assert got[2] == pytest.approx(ref[2], rel=1e-12)
    # no standstill of 2 s: none
    short = np.where(t < 1.5, 0.0, 10.0)
    assert standstill_zero(t, short, y) is None
    assert reference_standstill_zero(t, short, y) is None


def test_idle_hash_agrees_with_hashlib(tmp_path):
    path = tmp_path / "log.bin"
    data = os.urandom(3 << 20)
    path.write_bytes(data)
    assert file_sha256_idle(path).result() == hashlib.sha256(data).hexdigest()
    with pytest.raises(InputError, match="file not found"):
        file_sha256_idle(tmp_path / "gone.parquet").result()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice is Linux's")
def test_idle_hash_runs_at_the_lowest_priority(tmp_path, monkeypatch):
    import rptcal.provenance as provenance

    seen = []

    def spy(path):
        seen.append((os.getpriority(os.PRIO_PROCESS, threading.get_native_id()),
                     threading.current_thread().name))
        return "0" * 64

    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    monkeypatch.setattr(provenance, "file_sha256", spy)
    assert file_sha256_idle(tmp_path / "x").result() == "0" * 64
    assert seen == [(IDLE_NICE, "rptcal-sha256")]
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == mine  # unchanged


def _staircase_file(tmp_path):
    t, w, y = staircase(seed=7)
    path = tmp_path / "friction_hyd.parquet"
    pd.DataFrame({"t": t, "omega1": w.astype(np.float32), "tau1": y.astype(np.float32)}
                 ).to_parquet(path, index=False)
    return path


def test_fragment_hash_and_plateaus_are_the_logs(tmp_path):
    set_quiet(True)
    path = _staircase_file(tmp_path)
    out = tmp_path / "friction.h5"
    fit_friction([path], setup="hydraulic", output=out, offset="none")
    frag = read_fragment(out, kind="friction")
    assert [r.sha256 for r in frag.provenance] == [hashlib.sha256(path.read_bytes()).hexdigest()]
    log = read_log(path, keep_float32=True)
    want = friction_plateaus(log.t, log["omega1"], log["tau1"])[0]
    node = frag.groups["/friction/hydraulic/runner1"]
    assert node.datasets["plateau_omega"].tobytes() == want.omega.tobytes()
    assert node.datasets["plateau_tau"].tobytes() == want.tau.tobytes()


def test_unreadable_log_reports_after_its_hash_is_done(tmp_path, monkeypatch):
    import rptcal.provenance as provenance

    set_quiet(True)
    bad = tmp_path / "friction_bad.parquet"
    bad.write_bytes(b"PAR1 this is not a parquet file PAR1")
    out = tmp_path / "friction.h5"
    hashed = []
    real = provenance.file_sha256

    def slow(path):
        time.sleep(0.3)
        digest = real(path)
        hashed.append(digest)
        return digest

    monkeypatch.setattr(provenance, "file_sha256", slow)
    with pytest.raises(InputError, match="friction_bad.parquet: cannot read as Parquet"):
        fit_friction([bad], setup="hydraulic", output=out)
    assert hashed == [hashlib.sha256(bad.read_bytes()).hexdigest()]  # no work left behind
    assert not out.exists()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_two_sample_range_is_ndimage_max_minus_min(dtype):
    from scipy import ndimage

    from rptcal.plateaus import running_range

    rng = np.random.default_rng(11)
    x = (rng.normal(size=5000) * 10.0 ** rng.uniform(-6, 6, 5000)).astype(dtype)
    x[::97] = 0.0
    x[1::89] = -0.0
    x[2::53] = np.round(x[2::53], 1)
    ref = (ndimage.maximum_filter1d(x, size=2, mode="nearest")
           - ndimage.minimum_filter1d(x, size=2, mode="nearest"))
    got = running_range(x, 2)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)


_FAULTS = r"""
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from rptcal.allocator import keep_freed_memory
    assert keep_freed_memory()
def churn():  # the temporaries of a plateau detection: several 576-kB arrays at once
    arrays = [np.ones(72_000) for _ in range(6)]
    return sum(float(a[::4096].sum()) for a in arrays)
churn()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    churn()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 50)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc, Linux's counts")
def test_freed_memory_is_reused_without_page_faults():
    import subprocess

    from rptcal.allocator import keep_freed_memory

    if not keep_freed_memory():
        pytest.skip("the C library is not glibc")
    faults = float(subprocess.run([sys.executable, "-c", _FAULTS, "keep"], check=True,
                                  capture_output=True, text=True).stdout)
    pages = 6 * 72_000 * 8 / 4096  # fresh pages for every array (glibc's default here: all)
    assert faults < 0.05 * pages, faults
