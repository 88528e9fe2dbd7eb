"""The canonical serialisation and content hash of bundle trees (rptcal.bundle.canonical)."""

from __future__ import annotations

import copy
import hashlib
import random
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rptcal.bundle.canonical import MAGIC, canonical_bytes, content_hash, values_equal
from rptcal.errors import BundleError
from rptcal.io.hdf5tree import Node, read_tree, write_tree


def test_byte_format_by_hand():
    # The byte string of docs/bundle-schema.md, spelled out: u32/u64 little-endian lengths.
    tree = {"/g": Node(datasets={"x": np.array([1.5]), "s": np.array(["a", "é"], dtype=object)}),
            "/": Node(attrs={"v": 1, "content_sha256": "ignored"})}
    expected = (
        b"rptcal-canonical-v1\n"
        + b"G" + b"\x01\x00\x00\x00/"
        + b"A" + b"\x01\x00\x00\x00/" + b"\x01\x00\x00\x00v" + b"\x03\x00\x00\x00<i8"
        + b"\x00\x00\x00\x00"                                   # ndim 0
        + b"\x08\x00\x00\x00\x00\x00\x00\x00" + b"\x01\x00\x00\x00\x00\x00\x00\x00"
        + b"G" + b"\x02\x00\x00\x00/g"
        + b"D" + b"\x02\x00\x00\x00/g" + b"\x01\x00\x00\x00s" + b"\x03\x00\x00\x00str"
        + b"\x01\x00\x00\x00" + b"\x02\x00\x00\x00\x00\x00\x00\x00"        # ndim 1, shape (2,)
        + b"\x0b\x00\x00\x00\x00\x00\x00\x00"                              # payload: 11 bytes
        + b"\x01\x00\x00\x00a" + b"\x02\x00\x00\x00\xc3\xa9"
        + b"D" + b"\x02\x00\x00\x00/g" + b"\x01\x00\x00\x00x" + b"\x03\x00\x00\x00<f8"
        + b"\x01\x00\x00\x00" + b"\x01\x00\x00\x00\x00\x00\x00\x00"
        + b"\x08\x00\x00\x00\x00\x00\x00\x00" + struct.pack("<d", 1.5)
    )
    assert canonical_bytes(tree) == expected
    assert content_hash(tree) == hashlib.sha256(expected).hexdigest()


def test_exclude_forms():
    tree = {"/": Node(attrs={"created": "t1", "version": 1}),
            "/a": Node(attrs={"k": 2.0}, datasets={"d": np.arange(3)})}
    bare = {"/": Node(attrs={"version": 1}), "/a": Node(attrs={"k": 2.0},
                                                        datasets={"d": np.arange(3)})}
    assert content_hash(tree, exclude=("created",)) == content_hash(bare)
    no_k = {"/": Node(attrs={"created": "t1", "version": 1}), "/a": Node(datasets={"d": np.arange(3)})}
    assert content_hash(tree, exclude=("/a@k",)) == content_hash(no_k)
    no_d = {"/": Node(attrs={"created": "t1", "version": 1}), "/a": Node(attrs={"k": 2.0})}
    assert content_hash(tree, exclude=("/a/d",)) == content_hash(no_d)
    assert content_hash(tree) != content_hash(bare)


def test_typing_rules():
    # scalars by category: numpy and Python numbers of the same value hash alike
    assert values_equal(np.float32(1.5), 1.5, attribute=True)
    assert values_equal(np.int16(3), 3, attribute=True)
    assert values_equal(np.array(2.0), 2.0, attribute=True)
    assert not values_equal(3, 3.0, attribute=True)        # integer and real differ
    assert not values_equal(True, 1, attribute=True)
    assert values_equal(["a", "b"], np.array(["a", "b"], dtype=object), attribute=True)
    assert values_equal([], np.array([], dtype=float), attribute=True)
    # datasets keep their dtype, big-endian is normalised
    assert values_equal(np.arange(3, dtype=">i4"), np.arange(3, dtype="<i4"))
    assert not values_equal(np.arange(3, dtype="<i4"), np.arange(3, dtype="<i8"))
    assert not values_equal(np.zeros((2, 3)), np.zeros((3, 2)))
    assert values_equal(np.array(["x"], dtype="U1"), np.array(["x"], dtype=object))


def test_unsupported_types():
    with pytest.raises(BundleError, match="unsupported data type"):
        content_hash({"/a": Node(datasets={"t": np.array(["2020-01-01"], dtype="datetime64[D]")})})
    with pytest.raises(BundleError, match="unsupported attribute type"):
        content_hash({"/a": Node(attrs={"d": {"x": 1}})})
    with pytest.raises(BundleError, match="64 bits"):
        content_hash({"/a": Node(attrs={"n": 2**64})})


def test_implicit_groups_count():
    # "/a" is a group of "/a/b" whether it is spelled out or not; an empty leaf group counts
    assert content_hash({"/a/b": Node()}) == content_hash({"/a": Node(), "/a/b": Node()})
    assert content_hash({"/a/b": Node()}) != content_hash({"/a": Node()})


# --------------------------------------------------------------------------------------------------
# hypothesis: random trees
# --------------------------------------------------------------------------------------------------

_TEXT = st.text(alphabet=st.characters(blacklist_characters="\x00",
                                       blacklist_categories=("Cs",)), max_size=6)
_NAME = st.text(alphabet="abxyzλ_09", min_size=1, max_size=4)
_DTYPES = st.sampled_from(["<f8", ">f8", "<f4", "<i8", ">i4", "|i1", "|u1", "<u2", "|b1", "<c16"])


@st.composite
def _dataset(draw):
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4))
    if draw(st.booleans()) and draw(st.booleans()):
        n = int(np.prod(shape)) if shape else 1
        items = draw(st.lists(_TEXT, min_size=n, max_size=n))
        return np.array(items, dtype=object).reshape(shape)
    return draw(hnp.arrays(draw(_DTYPES), shape))


_ATTR = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(width=32).map(np.float32),
    st.integers(-100, 100).map(np.int32),
    _TEXT,
    st.lists(_TEXT, min_size=1, max_size=3),
    hnp.arrays(st.sampled_from(["<f8", "<i4", "|b1"]), st.integers(1, 4)),
)


@st.composite
def _tree(draw):
    paths = draw(st.lists(st.lists(_NAME.map(lambda s: "g" + s), min_size=1, max_size=3)
                          .map(lambda parts: "/" + "/".join(parts)), min_size=1, max_size=4,
                          unique=True))
    tree = {"/": Node(attrs=draw(st.dictionaries(_NAME, _ATTR, max_size=3)))}
    for p in paths:
        tree[p] = Node(attrs=draw(st.dictionaries(_NAME, _ATTR, max_size=3)),
                       datasets=draw(st.dictionaries(_NAME.map(lambda s: "d" + s), _dataset(),
                                                     max_size=3)))
    return tree


def _shuffled(tree: dict, seed: int) -> dict:
    rnd = random.Random(seed)
    keys = list(tree)
    rnd.shuffle(keys)
    out = {}
    for k in keys:
        n = copy.deepcopy(tree[k])
        a, d = list(n.attrs.items()), list(n.datasets.items())
        rnd.shuffle(a)
        rnd.shuffle(d)
        out[k] = Node(attrs=dict(a), datasets=dict(d))
    return out


@settings(max_examples=60, deadline=None)
@given(tree=_tree(), seed=st.integers(0, 1000))
def test_hash_stable_and_order_free(tree, seed):
    data = canonical_bytes(tree)
    assert data.startswith(MAGIC)
    assert content_hash(tree) == hashlib.sha256(data).hexdigest()
    assert canonical_bytes(_shuffled(tree, seed)) == data


@settings(max_examples=40, deadline=None)
@given(tree=_tree())
def test_write_read_same_hash(tree):
    with tempfile.TemporaryDirectory() as d:
        path = write_tree(Path(d) / "t.h5", tree)
        back = read_tree(path)
    assert content_hash(back) == content_hash(tree)


def _perturbed(value, attribute: bool):
    """The value with one element changed (same type and shape)."""
    if isinstance(value, bool | np.bool_):
        return not value
    if isinstance(value, str):
        return value + "x"
    if isinstance(value, list):
        return [value[0] + "x", *value[1:]]
    if isinstance(value, int | np.integer):
        return type(value)(int(value) + 1) if abs(int(value)) < 2**62 else type(value)(0)
    if isinstance(value, float | np.floating):
        return type(value)(0.0 if not np.isfinite(value) or value != 0.0 else 1.0)
    arr = np.array(value, copy=True)
    flat = arr.reshape(-1)
    if arr.dtype.kind == "O":
        flat[0] = str(flat[0]) + "x"
    elif arr.dtype.kind == "b":
        flat[0] = not flat[0]
    elif arr.dtype.kind in "iu":
        flat[0] = 1 if flat[0] == 0 else 0
    else:
        flat[0] = 1.0 if flat[0] == 0 else 0.0
    return arr


@settings(max_examples=60, deadline=None)
@given(tree=_tree(), data=st.data())
def test_any_change_changes_hash(tree, data):
    items = [(k, "a", n) for k, node in tree.items() for n in node.attrs] + \
            [(k, "d", n) for k, node in tree.items() for n, v in node.datasets.items()
             if np.asarray(v).size]
    if not items:
        return
    key, kind, name = data.draw(st.sampled_from(items))
    changed = copy.deepcopy(tree)
    if kind == "a":
        changed[key].attrs[name] = _perturbed(changed[key].attrs[name], True)
    else:
        changed[key].datasets[name] = _perturbed(changed[key].datasets[name], False)
    assert content_hash(changed) != content_hash(tree)
