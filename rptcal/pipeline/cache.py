"""Stage cache of the pipeline: a stage is skipped when its inputs and options are unchanged.

After a stage succeeds, the pipeline writes ``<output>.key`` beside the output: the SHA-256 of a
canonical JSON document holding the stage name, its options, the rptcal version and the SHA-256 of
every input file. The next run recomputes the key; the same key and an existing output mean the
stage is skipped.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from rptcal import __version__
from rptcal.io.atomic import atomic_write_text
from rptcal.provenance import file_sha256


def _plain(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def stage_key(stage: str, inputs: list[Path], options: dict[str, Any]) -> str:
    """The cache key of a stage run: SHA-256 over name, options, version and input hashes."""
    doc = {
        "stage": stage,
        "rptcal": __version__,
        "options": _plain(options),
        "inputs": [[str(p), file_sha256(p)] for p in inputs],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def key_path(output: Path) -> Path:
    return output.with_name(output.name + ".key")


def is_fresh(output: Path, key: str, *, key_file: Path | None = None) -> bool:
    """True when ``output`` exists and was made with the same key.

    Parameters
    ----------
    output : Path
        The stage's output.
    key : str
        The key of this run (:func:`stage_key`).
    key_file : Path, optional
        Where the key is kept, when not beside the output (:func:`key_path`).
    """
    kp = key_file if key_file is not None else key_path(output)
    return output.exists() and kp.exists() and kp.read_text().strip() == key


def remember(output: Path, key: str, *, key_file: Path | None = None) -> None:
    """Record the key of a finished stage beside its output (or in ``key_file``)."""
    kp = key_file if key_file is not None else key_path(output)
    atomic_write_text(kp, key + "\n", force=True)
