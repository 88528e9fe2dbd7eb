"""Shared fixtures: the committed synthetic reference datasets and their ground truth."""

from __future__ import annotations

import os

# One BLAS thread per process: on 2 shared cores, thread oversubscription makes a single
# LinearNDInterpolator call take seconds instead of milliseconds.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import json  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"


@pytest.fixture(autouse=True)
def _no_warnings_from_earlier_tests():
    """Each test starts with no recorded warnings (``rptcal.console``). The CLI clears them at
    the start of a command, the Python API does not, so a stage called directly by one test
    left its warnings in a later test's ``--json`` summary, depending on which tests pytest-xdist
    ran before it in the same process."""
    from rptcal.console import clear_warnings

    clear_warnings()
    yield


@pytest.fixture(scope="session")
def datasets_dir() -> Path:
    """The committed synthetic datasets (``rptcal synth datasets --seed 0``)."""
    if not (DATASETS / "truth.json").exists():
        pytest.skip("datasets/ not generated")
    return DATASETS


@pytest.fixture(scope="session")
def truth(datasets_dir: Path) -> dict:
    """Ground truth of the committed synthetic datasets."""
    return json.loads((datasets_dir / "truth.json").read_text())
