"""``rptcal synth``: write the synthetic reference datasets, their rig file and ground truth.

A thin command layer over :func:`rptcal.synth.generate`: it shows the progress of the simulation
and of the writes on stderr and ends with a short summary of what was written (files, sizes and a
few true values). The datasets are SYNTHETIC: simulated from a model rig with known parameters,
not measured.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from rptcal.commands.outputs import check_output_folder, write_marker
from rptcal.console import Progress, info
from rptcal.options import Synth as SynthOptions
from rptcal.synth import OUTPUT_FILES, generate

__all__ = ["synth"]

_LABELS = {"simulate": "simulating the rig tests (samples)", "write": "writing files"}


class _StageProgress:
    """Adapts ``progress(stage, done, total)`` to one :class:`~rptcal.console.Progress` per stage."""

    def __init__(self) -> None:
        self._stage: str | None = None
        self._bar: Progress | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self._stage:
            self.close()
            self._stage = stage
            self._bar = Progress(_LABELS.get(stage, stage), total)
        bar = self._bar
        assert bar is not None
        if done > bar.done:
            bar.advance(done - bar.done)
        if done >= total:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self._bar = None
        self._stage = None


def _size(n: int) -> str:
    return f"{n / 1e6:.2f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def _legacy_synth(folder: Path) -> set[str] | None:
    """The files of a synth run by an rptcal without the output marker, from its truth.json."""
    try:
        truth = json.loads((folder / "truth.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not (isinstance(truth, dict) and {"seed", "generator", "logs"} <= set(truth)
            and isinstance(truth["logs"], dict)):
        return None
    return {str(name) for name in truth["logs"]} | {
        n for n in OUTPUT_FILES if not n.endswith(".parquet")}   # rig.toml, truth.json…


def synth(outdir: str | os.PathLike, *, seed: int = SynthOptions.seed, force: bool = False) -> dict:
    """Write the synthetic reference datasets into ``outdir`` (see :func:`rptcal.synth.generate`).

    Parameters
    ----------
    outdir : str or path-like
        Output folder (created if missing).
    seed : int
        Seed of every random stream; the same seed gives identical files.
    force : bool
        Replace existing files (without it an existing output is refused before anything is
        written).

    Returns
    -------
    dict
        ``{"files": [written paths], "truth": truth}``.

    Raises
    ------
    OutputExistsError
        An output file exists and ``force`` is false.
    InputError
        ``seed`` is not a whole number ≥ 0; with ``force``: a file that would be replaced is not
        an earlier output of ``synth`` (the folder's marker does not list it), or ``outdir`` is a
        file.
    """
    SynthOptions(seed=seed)                                  # checks the options
    check_output_folder(outdir, "synth", force=force, writes=OUTPUT_FILES, legacy=_legacy_synth)
    progress = _StageProgress()
    try:
        result = generate(outdir, seed=seed, force=force, progress=progress,
                          before_write=lambda: write_marker(outdir, "synth", OUTPUT_FILES))
    finally:
        progress.close()
    sizes = {Path(p).name: Path(p).stat().st_size for p in result["files"]}
    total = sum(sizes.values())
    truth = result["truth"]
    info(f"wrote {len(sizes)} SYNTHETIC dataset files to {outdir} ({_size(total)}, seed {seed}):")
    for name, n in sizes.items():
        rows = truth["logs"].get(name, {}).get("rows")
        info(f"  {name:34s} {_size(n):>9s}" + (f"  {rows} rows" if rows is not None else ""))
    fr, inertia = truth["friction"], truth["inertia"]
    for r in ("runner1", "runner2"):
        h, e = fr["hydraulic"][r], fr["emulator"][r]
        info(f"  true {r}: hydraulic J={inertia['hydraulic'][r]:.3g} kg·m², "
             f"alpha={h['alpha']:.3g} N·m·s, beta={h['beta']:.3g} N·m; emulator "
             f"J={inertia['emulator'][r]:.3g} kg·m², alpha≈{e['alpha']:.3g}, "
             f"beta≈{e['beta']:.3g} (linear fit); DTC lag {truth['dtc'][r]['lag'] * 1e3:.3g} ms")
    return result
