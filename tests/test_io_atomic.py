"""Atomic writes and the no-overwrite rule (SPEC §4)."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from rptcal.errors import InputError, OutputExistsError, RptcalError
from rptcal.io.atomic import atomic_write, atomic_write_bytes, atomic_write_text, ensure_can_write


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


def test_write_text_and_bytes(tmp_path):
    out = atomic_write_text(tmp_path / "a.txt", "héllo\n")
    assert out.read_text(encoding="utf-8") == "héllo\n"
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert _listing(tmp_path) == ["a.txt", "b.bin"]  # no temporary file left behind


def test_existing_output_refused_without_force(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(OutputExistsError, match=r"out\.txt: output exists \(use --force"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    with pytest.raises(OutputExistsError):
        ensure_can_write(target)


def test_force_overwrites(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    atomic_write_text(target, "new", force=True)
    assert target.read_text() == "new"
    assert _listing(tmp_path) == ["out.txt"]


def test_writer_exception_leaves_no_file(tmp_path):
    target = tmp_path / "run.h5"
    seen = {}
    with pytest.raises(ZeroDivisionError):
        with atomic_write(target) as tmp:
            seen["tmp"] = tmp
            with h5py.File(tmp, "w") as f:
                f["x"] = np.arange(10)
            raise ZeroDivisionError
    assert not target.exists()
    assert not seen["tmp"].exists()
    assert _listing(tmp_path) == []


def test_writer_exception_keeps_old_file_with_force(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target, force=True) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert _listing(tmp_path) == ["out.txt"]


def test_temp_keeps_suffix_in_same_folder(tmp_path):
    target = tmp_path / "sub" / "run.h5"
    with atomic_write(target) as tmp:
        assert tmp.parent == target.parent  # same folder → rename is atomic
        assert tmp.suffix == ".h5"
        assert tmp.name.startswith(".run.")
        assert not tmp.exists()
        tmp.write_bytes(b"x")
    assert target.read_bytes() == b"x"


def test_parent_folders_created(tmp_path):
    target = tmp_path / "a" / "b" / "c.txt"
    assert ensure_can_write(target) == target
    assert target.parent.is_dir()


def test_concurrent_creation_not_overwritten(tmp_path):
    """A file that appears while we write is not replaced (exclusive final rename)."""
    target = tmp_path / "out.txt"
    with pytest.raises(OutputExistsError):
        with atomic_write(target) as tmp:
            tmp.write_text("mine")
            target.write_text("theirs")  # another process wins the race
    assert target.read_text() == "theirs"
    assert _listing(tmp_path) == ["out.txt"]


def test_writer_that_writes_nothing(tmp_path):
    with pytest.raises(RptcalError, match="produced no file"):
        with atomic_write(tmp_path / "x.csv"):
            pass
    assert _listing(tmp_path) == []


def test_output_is_a_folder(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        ensure_can_write(tmp_path / "d", force=True)


def test_parent_is_a_file(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(InputError, match="output folder"):
        ensure_can_write(tmp_path / "f" / "x.txt")


def test_permissions_follow_umask(tmp_path):
    target = atomic_write_text(tmp_path / "p.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
