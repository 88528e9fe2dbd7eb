"""Canonical serialisation of a bundle tree and its content hash (SPEC §5 ``content_sha256``).

The content hash of a bundle is the SHA-256 of the byte string defined here. It covers every
group, every group attribute and every dataset of the tree, except the root attribute
``content_sha256`` itself; in particular ``created``, ``version`` and ``parent_sha256`` *are*
covered. :func:`content_hash` can leave out further items (``exclude=``), e.g. to compare two
builds of the same fragments apart from their creation time and version::

    content_hash(tree, exclude=("created", "version", "parent_sha256"))

Byte format (version 1)
-----------------------
All integers are unsigned little-endian; ``lp(b)`` is a byte string prefixed by its length
(``u32``); text is UTF-8. The serialisation is::

    b"rptcal-canonical-v1\\n"  followed by one record per item

Items are ordered by their group path (the normalised ``/a/b`` form, compared as UTF-8 bytes);
within one group come first the group record, then its attribute records ordered by name, then its
dataset records ordered by name (names compared as UTF-8 bytes). Every ancestor of a group is a
group too (``/tables`` for ``/tables/pump/runner1``), so a tree and the same tree read back from
HDF5 have the same groups. The records are::

    group      b"G" lp(path)
    attribute  b"A" lp(group path) lp(name) VALUE
    dataset    b"D" lp(group path) lp(name) VALUE

    VALUE      lp(dtype) u32(ndim) u64(dim_1) … u64(dim_ndim) u64(len(payload)) payload

``dtype`` is the numpy type string in little-endian form (``"<f8"``, ``"<i4"``, ``"|b1"``,
``"|u1"``, ``"<c16"``; a big-endian array is converted first) and ``payload`` is the array's raw
C-order bytes in that dtype; text arrays have ``dtype`` ``"str"`` and a payload that is the
concatenation of ``lp(utf-8 of each element)`` in C order. Only booleans, integers, floats,
complex numbers and text are allowed.

Attributes are typed so that the value written to HDF5 and the value read back serialise alike:
a scalar (Python or numpy, or a 0-d array) is ``"|b1"`` if boolean, ``"<i8"`` if integer,
``"<f8"`` if real, ``"<c16"`` if complex and ``"str"`` if text, always with ``ndim`` 0; a list of
text is a 1-d ``"str"`` array; any other list or array keeps its numpy dtype and shape (an empty
list is ``"<f8"`` of shape ``(0,)``, as :mod:`rptcal.io.hdf5tree` writes it). Datasets keep their
numpy dtype and shape (a dataset of Python objects is text). NaN values are hashed by their bytes.
"""

from __future__ import annotations

import hashlib
import numbers
import struct
from collections.abc import Collection, Iterator, Mapping
from typing import Any

import numpy as np

from rptcal.errors import BundleError
from rptcal.io.hdf5tree import Node, norm_path

__all__ = [
    "MAGIC",
    "HASH_ATTR",
    "canonical_value",
    "encode_value",
    "canonical_bytes",
    "content_hash",
    "values_equal",
]

#: The first bytes of the serialisation; a new byte format gets a new magic.
MAGIC = b"rptcal-canonical-v1\n"
#: The root attribute that holds the content hash (never part of the serialisation).
HASH_ATTR = "content_sha256"

_NUMERIC_KINDS = "biufc"


def _lp(data: bytes) -> bytes:
    return struct.pack("<I", len(data)) + data


def _utf8(text: str, what: str) -> bytes:
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise BundleError(f"{what}: text is not valid UTF-8 ({exc.reason})") from None


def _text(value: Any, what: str) -> str:
    if isinstance(value, bytes | np.bytes_):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            raise BundleError(f"{what}: bytes that are not UTF-8 text") from None
    return str(value)


def _text_array(arr: np.ndarray, what: str) -> tuple[str, tuple[int, ...], bytes]:
    flat = [_utf8(_text(v, what), what) for v in arr.ravel(order="C").tolist()]
    return "str", tuple(int(n) for n in arr.shape), b"".join(_lp(b) for b in flat)


def _numeric_array(arr: np.ndarray, what: str) -> tuple[str, tuple[int, ...], bytes]:
    if arr.dtype.kind not in _NUMERIC_KINDS or arr.dtype.fields is not None:
        raise BundleError(f"{what}: unsupported data type {arr.dtype} (only booleans, integers, "
                          "floats, complex numbers and text may be stored)")
    little = arr.dtype.newbyteorder("<")  # no-op for "|" (byte-sized) and little-endian types
    data = np.ascontiguousarray(arr, dtype=little)
    return little.str, tuple(int(n) for n in arr.shape), data.tobytes(order="C")


def _scalar(value: Any, what: str) -> tuple[str, tuple[int, ...], bytes]:
    if isinstance(value, bool | np.bool_):
        return "|b1", (), b"\x01" if value else b"\x00"
    if isinstance(value, numbers.Integral):
        iv = int(value)
        if not -(2**63) <= iv < 2**63:
            raise BundleError(f"{what}: integer {iv} does not fit in 64 bits")
        return "<i8", (), struct.pack("<q", iv)
    if isinstance(value, numbers.Real):
        return "<f8", (), struct.pack("<d", float(value))
    if isinstance(value, numbers.Complex):
        c = complex(value)
        return "<c16", (), struct.pack("<dd", c.real, c.imag)
    if isinstance(value, str | bytes | np.str_ | np.bytes_):
        return "str", (), _lp(_utf8(_text(value, what), what))
    raise BundleError(f"{what}: unsupported attribute type {type(value).__name__}")


def canonical_value(value: Any, *, attribute: bool = False, what: str = "value") \
        -> tuple[str, tuple[int, ...], bytes]:
    """The canonical ``(dtype, shape, payload)`` of a dataset or attribute value.

    Parameters
    ----------
    value : array-like, scalar or str
        The value as held in a tree (or read back from HDF5).
    attribute : bool
        Apply the attribute typing rules (scalars by category, lists of text as text arrays).
    what : str
        Where the value lives, for error messages.

    Returns
    -------
    tuple
        The dtype string, the shape and the payload bytes of the byte format above.

    Raises
    ------
    BundleError
        For a type that cannot be stored (objects, structured arrays, dates…).
    """
    if attribute:
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value[()]
        if isinstance(value, list | tuple):
            if value and all(isinstance(v, str | np.str_) for v in value):
                return _text_array(np.array(list(value), dtype=object), what)
            value = np.asarray(value) if value else np.array([], dtype=float)
        if not isinstance(value, np.ndarray):
            return _scalar(value, what)
    arr = np.asarray(value)
    if arr.dtype.kind in ("U", "S", "O"):
        return _text_array(arr, what)
    return _numeric_array(arr, what)


def encode_value(value: Any, *, attribute: bool = False, what: str = "value") -> bytes:
    """The ``VALUE`` bytes of a dataset or attribute (see the module docstring)."""
    dtype, shape, payload = canonical_value(value, attribute=attribute, what=what)
    return (_lp(dtype.encode("ascii")) + struct.pack("<I", len(shape))
            + b"".join(struct.pack("<Q", n) for n in shape)
            + struct.pack("<Q", len(payload)) + payload)


def values_equal(a: Any, b: Any, *, attribute: bool = False) -> bool:
    """True when two values have the same canonical serialisation (same dtype, shape, bytes)."""
    try:
        return encode_value(a, attribute=attribute) == encode_value(b, attribute=attribute)
    except BundleError:
        return False


def _all_groups(tree: Mapping[str, Node]) -> list[str]:
    groups = {"/"}
    for key in tree:
        parts = [p for p in norm_path(key).split("/") if p]
        for i in range(1, len(parts) + 1):
            groups.add("/" + "/".join(parts[:i]))
    return sorted(groups, key=lambda p: p.encode("utf-8"))


def _parse_exclude(exclude: Collection[str]) -> tuple[set[tuple[str, str]], set[tuple[str, str]]]:
    attrs = {("/", HASH_ATTR)}
    datasets: set[tuple[str, str]] = set()
    for item in exclude:
        if "@" in item and item.startswith("/"):
            group, name = item.rsplit("@", 1)
            attrs.add((norm_path(group), name))
        elif item.startswith("/"):
            group, _, name = norm_path(item).rpartition("/")
            datasets.add((group or "/", name))
        else:
            attrs.add(("/", item))
    return attrs, datasets


def canonical_records(tree: Mapping[str, Node], exclude: Collection[str] = ()) -> Iterator[bytes]:
    """The records of the canonical serialisation of ``tree``, in order (see module docstring)."""
    skip_attrs, skip_datasets = _parse_exclude(exclude)
    merged: dict[str, Node] = {}
    for key, node in tree.items():
        gp = norm_path(key)
        if gp in merged:  # two spellings of one path: treat as one group
            merged[gp] = Node(attrs={**merged[gp].attrs, **node.attrs},
                              datasets={**merged[gp].datasets, **node.datasets})
        else:
            merged[gp] = node
    for gp in _all_groups(merged):
        gbytes = _utf8(gp, gp)
        yield b"G" + _lp(gbytes)
        node = merged.get(gp)
        if node is None:
            continue
        for name in sorted(node.attrs, key=lambda s: s.encode("utf-8")):
            if (gp, name) in skip_attrs:
                continue
            what = f"{gp} attribute '{name}'"
            yield (b"A" + _lp(gbytes) + _lp(_utf8(name, what))
                   + encode_value(node.attrs[name], attribute=True, what=what))
        for name in sorted(node.datasets, key=lambda s: s.encode("utf-8")):
            if (gp, name) in skip_datasets:
                continue
            what = f"{gp} dataset '{name}'"
            yield (b"D" + _lp(gbytes) + _lp(_utf8(name, what))
                   + encode_value(node.datasets[name], what=what))


def canonical_bytes(tree: Mapping[str, Node], exclude: Collection[str] = ()) -> bytes:
    """The canonical serialisation of ``tree`` (``MAGIC`` + records), see the module docstring.

    Parameters
    ----------
    tree : dict
        ``{group path: Node}`` as written or read by :mod:`rptcal.io.hdf5tree`.
    exclude : collection of str
        Items to leave out besides the root ``content_sha256``: a bare name is a root attribute
        (``"created"``), ``"/group@name"`` an attribute of a group, ``"/group/name"`` a dataset.

    Returns
    -------
    bytes
    """
    return MAGIC + b"".join(canonical_records(tree, exclude))


def content_hash(tree: Mapping[str, Node], exclude: Collection[str] = ()) -> str:
    """SHA-256 (64 lowercase hex digits) of :func:`canonical_bytes` of ``tree``.

    Parameters
    ----------
    tree : dict
        ``{group path: Node}``.
    exclude : collection of str
        Further items to leave out (see :func:`canonical_bytes`); the root attribute
        ``content_sha256`` is always left out.

    Returns
    -------
    str
        The content hash; with the default ``exclude`` it is the bundle's ``content_sha256``.
    """
    h = hashlib.sha256(MAGIC)
    for record in canonical_records(tree, exclude):
        h.update(record)
    return h.hexdigest()
