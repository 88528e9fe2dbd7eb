"""Benchmark: the bundle loader's check of foreign objects with labelled tables (issue #17 item 4).

``rptcal.bundle.load`` checks that a bundle holds nothing its content hash does not cover. With
the tables labelled (HDF5 dimension scales and ``units``, :mod:`rptcal.bundle.layout.labels`) the
check must verify each label against the layout; it walks the file with HDF5's own visitors
(:func:`rptcal.bundle.layout.labels.foreign_objects`). Baseline: the check as it was before
(``h5py`` ``visititems_links`` and one ``get`` per link, refusing every dataset attribute),
copied here, on the same bundle without labels. Also printed: labelling a bundle at build time.

The bundle is the newest ``bundles/*.h5`` (``make demo``), else one built from the test helpers'
fragments. Each figure is the median of ``--repeat`` runs.

Usage: ``python benchmarks/bench_bundle_labels.py [--repeat K] [--json]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import h5py

ROOT = Path(__file__).resolve().parents[1]


def baseline_foreign_objects(path: Path) -> list[str]:
    """The check before issue #17 (``rptcal.bundle._foreign_objects`` as it was)."""
    found: list[str] = []
    with h5py.File(path, "r") as fh:
        def visit(name: str, link: Any) -> None:
            if isinstance(link, h5py.SoftLink | h5py.ExternalLink):
                found.append(f"/{name}: a link ({type(link).__name__}) is not allowed in a bundle")
                return
            obj = fh.get(name)
            if isinstance(obj, h5py.Dataset) and len(obj.attrs):
                found.append(f"/{name}: dataset attributes are not part of a bundle")
            elif isinstance(obj, h5py.Datatype):
                found.append(f"/{name}: a named datatype is not part of a bundle")
        fh.visititems_links(visit)
    return found


def _bundle(tmp: Path) -> Path:
    shipped = sorted((ROOT / "bundles").glob("*-v[0-9]*.h5"))
    if shipped:
        return shipped[-1]
    sys.path.insert(0, str(ROOT / "tests"))
    from test_bundle_helpers import all_fragments, write_rig

    import rptcal.bundle as B

    return B.build(all_fragments(tmp), write_rig(tmp), "bench", tmp / "out").path


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from rptcal.bundle.layout.labels import foreign_objects, label_file

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        plain = _bundle(tmp)
        labelled = tmp / "labelled.h5"

        def label() -> None:
            shutil.copyfile(plain, labelled)
            label_file(labelled)

        copy_ms = _median_ms(lambda: shutil.copyfile(plain, labelled), args.repeat)
        label_ms = _median_ms(label, args.repeat) - copy_ms
        assert foreign_objects(labelled) == [] and foreign_objects(plain) == []
        out = {
            "bundle": str(plain),
            "baseline_unlabelled_ms": _median_ms(lambda: baseline_foreign_objects(plain),
                                                 args.repeat),
            "new_unlabelled_ms": _median_ms(lambda: foreign_objects(plain), args.repeat),
            "new_labelled_ms": _median_ms(lambda: foreign_objects(labelled), args.repeat),
            "label_file_ms": label_ms,
        }
    base = out["baseline_unlabelled_ms"]
    out["ratio_unlabelled"] = out["new_unlabelled_ms"] / base
    out["ratio_labelled"] = out["new_labelled_ms"] / base
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"bundle: {out['bundle']}")
    print(f"foreign-object check, baseline (before #17), unlabelled: {base:8.2f} ms")
    print(f"foreign-object check, new, unlabelled bundle:         {out['new_unlabelled_ms']:8.2f} ms"
          f"  ({out['ratio_unlabelled']:.2f}x the baseline)")
    print(f"foreign-object check, new, labelled bundle:           {out['new_labelled_ms']:8.2f} ms"
          f"  ({out['ratio_labelled']:.2f}x the baseline)")
    print(f"labelling the bundle at build time:                   {out['label_file_ms']:8.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
