"""Shared fixtures: the committed synthetic reference datasets and their ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"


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
