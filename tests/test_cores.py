"""The worker pool and the per-drivetrain threading of fit-friction."""

from __future__ import annotations

import threading

import pytest

import rptcal.commands.fit_friction as ff
from rptcal.cores import usable_cores, worker_pool


def test_worker_pool_is_one_per_process():
    assert worker_pool() is worker_pool()
    assert worker_pool()._max_workers == usable_cores() >= 1


@pytest.mark.parametrize("cores", [1, 2])
def test_each_in_threads_keeps_order_and_runs_the_first_here(monkeypatch, cores):
    monkeypatch.setattr(ff, "usable_cores", lambda: cores)
    where = {}

    def fn(x):
        where[x] = threading.current_thread() is threading.main_thread()
        return 10 * x

    assert ff._each_in_threads(fn, [1, 2, 3]) == [10, 20, 30]
    assert where[1] and (where[2] is (cores == 1))
    assert ff._each_in_threads(fn, []) == []


@pytest.mark.parametrize("bad", [1, 2])
def test_each_in_threads_raises_the_error_of_any_item(monkeypatch, bad):
    monkeypatch.setattr(ff, "usable_cores", lambda: 2)

    def fn(x):
        if x == bad:
            raise ValueError(f"item {x}")
        return x

    with pytest.raises(ValueError, match=f"item {bad}"):
        ff._each_in_threads(fn, [1, 2])
