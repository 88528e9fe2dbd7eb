"""Input hashes for provenance: computed now, or in the background while a command works."""

from __future__ import annotations

import hashlib

import pytest

from rptcal.errors import InputError
from rptcal.io.fragment import make_fragment
from rptcal.provenance import file_sha256, file_sha256_later


def test_sha256_now_and_later_agree_with_hashlib(tmp_path):
    path = tmp_path / "log.bin"
    data = bytes(range(256)) * 5000  # > one read buffer
    path.write_bytes(data)
    digest = hashlib.sha256(data).hexdigest()
    assert file_sha256(path) == digest
    assert file_sha256_later(path).result() == digest


def test_sha256_later_reports_a_missing_file(tmp_path):
    future = file_sha256_later(tmp_path / "gone.parquet")
    with pytest.raises(InputError, match="gone.parquet: file not found"):
        future.result()


def test_make_fragment_uses_the_hashes_started_earlier(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("t\n0\n")
    b.write_text("t\n1\n")
    started = {str(a): file_sha256_later(a)}
    frag = make_fragment("friction", {}, [a, b], hashes=started)
    assert [row.sha256 for row in frag.provenance] == [file_sha256(a), file_sha256(b)]
    assert [row.path for row in frag.provenance] == [str(a), str(b)]
