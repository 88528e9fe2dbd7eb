"""Stage cache of the pipeline: a stage is skipped when its inputs, options and outputs are unchanged.

After a stage succeeds, the pipeline writes ``<output>.key`` beside the output (or in a given key
file). Its first line is the cache key: the SHA-256 of a canonical JSON document holding the
stage name, its options, the rptcal version and, per input file, its SHA-256, or, for the output
of an earlier stage of the same run, that stage's key (an output is trusted only when it is the
file its stage wrote, see below, so its key identifies it; a stage rerun to replace an edited
output does not invalidate the stages downstream). The following lines hold the SHA-256 of each
output as it was written::

    <key>
    <sha256>  <output file name>

The next run recomputes the key and the output hashes: the same key and the same outputs mean
the stage is skipped; an output that changed since (edited, replaced, truncated) means the stage
runs again (issue #14). A key file of an older rptcal, without output hashes, also reruns its
stage once.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rptcal import __version__
from rptcal.io.atomic import atomic_write_text
from rptcal.provenance import file_sha256

__all__ = ["stage_key", "key_path", "stage_state", "is_fresh", "remember"]


def _plain(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def stage_key(stage: str, inputs: list[Path], options: dict[str, Any], *,
              produced: Mapping[Path, str] | None = None) -> str:
    """The cache key of a stage run: SHA-256 over name, options, version and inputs.

    Parameters
    ----------
    stage : str
        The stage name.
    inputs : list of Path
        Its input files.
    options : dict
        Its options (plain values, paths).
    produced : mapping of Path to str, optional
        Inputs that are outputs of earlier stages of this run, checked by them: output → the key
        of the stage that wrote it, used in place of the file's hash.

    Returns
    -------
    str
        64 hex digits.
    """
    produced = produced or {}
    doc = {
        "stage": stage,
        "rptcal": __version__,
        "options": _plain(options),
        "inputs": [[str(p), f"stage:{produced[p]}" if p in produced else file_sha256(p)]
                   for p in inputs],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def key_path(output: Path) -> Path:
    """Where the key of ``output`` is kept by default: ``<output>.key`` beside it."""
    return output.with_name(output.name + ".key")


def _read_key_file(kp: Path) -> tuple[str, dict[str, str] | None]:
    """(key, {output name: sha256}) of a key file; the hashes are None for an older key file."""
    try:
        lines = kp.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return "", None
    if not lines:
        return "", None
    hashes: dict[str, str] = {}
    for line in lines[1:]:
        digest, sep, name = line.partition("  ")
        if sep and name:
            hashes[name] = digest.strip()
    return lines[0].strip(), (hashes or None)


def stage_state(outputs: Sequence[Path], key: str, *, key_file: Path | None = None
                ) -> tuple[str, str]:
    """Whether a stage can be skipped, and if not, why.

    Parameters
    ----------
    outputs : sequence of Path
        The stage's outputs; the first one names the default key file (:func:`key_path`).
    key : str
        The key of this run (:func:`stage_key`).
    key_file : Path, optional
        Where the key is kept, when not beside the first output.

    Returns
    -------
    (state, reason)
        ``state`` is ``"fresh"`` (skip), ``"new"`` (no output or no key yet), ``"changed"``
        (inputs or options changed) or ``"edited"`` (an output is not the file the stage
        wrote, or no hash of it was recorded); ``reason`` says it in words ("" when fresh).
    """
    kp = key_file if key_file is not None else key_path(outputs[0])
    missing = [p for p in outputs if not p.exists()]
    if missing or not kp.exists():
        return "new", (f"{missing[0].name} missing" if missing else "no cache key")
    stored, hashes = _read_key_file(kp)
    if stored != key:
        return "changed", "inputs or options changed"
    if hashes is None:
        return "edited", "no output hash recorded (older cache key)"
    for p in outputs:
        want = hashes.get(p.name)
        if want is None:
            return "edited", f"no hash of {p.name} recorded"
        try:
            got = file_sha256(p)
        except Exception:  # unreadable: write it again  # noqa: BLE001
            return "edited", f"{p.name} unreadable"
        if got != want:
            return "edited", (f"{p.name} changed since this stage wrote it (SHA-256 "
                              f"{got[:12]}…, written {want[:12]}…)")
    return "fresh", ""


def is_fresh(output: Path, key: str, *, key_file: Path | None = None) -> bool:
    """True when ``output`` exists, was made with the same key and is unchanged since.

    Parameters
    ----------
    output : Path
        The stage's output.
    key : str
        The key of this run (:func:`stage_key`).
    key_file : Path, optional
        Where the key is kept, when not beside the output (:func:`key_path`).
    """
    return stage_state([output], key, key_file=key_file)[0] == "fresh"


def remember(outputs: Path | Sequence[Path], key: str, *, key_file: Path | None = None) -> None:
    """Record the key of a finished stage and the SHA-256 of each of its outputs.

    Parameters
    ----------
    outputs : Path or sequence of Path
        The stage's outputs (the first names the default key file).
    key : str
        The stage's key.
    key_file : Path, optional
        Where to keep it, when not beside the first output.
    """
    outs = [outputs] if isinstance(outputs, Path) else list(outputs)
    kp = key_file if key_file is not None else key_path(outs[0])
    lines = [key] + [f"{file_sha256(p)}  {p.name}" for p in outs]
    atomic_write_text(kp, "\n".join(lines) + "\n", force=True)
