"""Atomic writes and the no-overwrite-without-``--force`` rule (SPEC §4).

Every output of rptcal is written to a temporary file in the folder of the final output and then
renamed onto it, so a failed or interrupted run never leaves a partial file under the output name.
Without ``force`` the final rename is exclusive (a hard link, which fails if the name exists), so a
file that another process created meanwhile is never overwritten either.

Examples
--------
>>> with atomic_write("out/run.h5") as tmp:          # doctest: +SKIP
...     with h5py.File(tmp, "w") as f:
...         f["t"] = t
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from rptcal.errors import InputError, OutputExistsError, RptcalError

__all__ = ["ensure_can_write", "atomic_write", "atomic_write_text", "atomic_write_bytes"]

# errno values with which os.link says "this file system cannot hard-link", not "the name exists".
_NO_LINK = {errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV, errno.EMLINK}


def _exists_message(path: Path) -> str:
    return f"{path}: output exists (use --force to overwrite)"


def ensure_can_write(path: str | os.PathLike, force: bool = False) -> Path:
    """Check that an output may be written, creating its parent folders.

    Parameters
    ----------
    path : str or path-like
        The output file.
    force : bool
        Allow overwriting an existing file.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    OutputExistsError
        The output exists and ``force`` is false.
    InputError
        The output is a folder, or its parent folder cannot be created.
    """
    target = Path(path)
    if target.is_dir():
        raise InputError(f"{target}: output is a folder, expected a file name")
    if target.exists() or target.is_symlink():
        if not force:
            raise OutputExistsError(_exists_message(target))
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise InputError(f"{target}: cannot create the output folder ({parent} is not a folder)"
                         ) from exc
    except OSError as exc:
        raise InputError(f"{target}: cannot create the output folder {parent} "
                         f"({exc.strerror or exc})") from exc
    return target


def _temp_name(target: Path) -> Path:
    """A fresh hidden name beside ``target`` that keeps its suffix (``.run.3f9a1c.tmp.h5``)."""
    suffix = "".join(target.suffixes[-1:])
    stem = target.name[: len(target.name) - len(suffix)] if suffix else target.name
    for _ in range(100):
        candidate = target.with_name(f".{stem}.{secrets.token_hex(4)}.tmp{suffix}")
        if not candidate.exists():
            return candidate
    raise RptcalError(f"{target}: cannot find a free temporary file name")  # pragma: no cover


def _fsync(path: Path) -> None:
    """Flush a file's (or folder's) data to disk; silently skipped where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _commit(tmp: Path, target: Path, force: bool) -> None:
    """Move the finished temporary file onto the target (exclusively unless ``force``)."""
    if force:
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise InputError(f"{target}: cannot write the output ({exc.strerror or exc})") from exc
        return
    try:
        os.link(tmp, target)
    except FileExistsError as exc:
        raise OutputExistsError(_exists_message(target)) from exc
    except OSError as exc:
        if exc.errno not in _NO_LINK:
            raise InputError(f"{target}: cannot write the output ({exc.strerror or exc})") from exc
        # No hard links on this file system: check-and-rename (a narrow race remains).
        if target.exists() or target.is_symlink():
            raise OutputExistsError(_exists_message(target)) from exc
        try:
            os.replace(tmp, target)
        except OSError as exc2:
            raise InputError(f"{target}: cannot write the output ({exc2.strerror or exc2})"
                             ) from exc2
        return
    tmp.unlink()


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Write a file atomically: yield a temporary path, rename it onto ``path`` on success.

    The temporary file lies in the output's folder and has the same suffix (``.NAME.XXXX.tmp.h5``),
    so writers that choose the format by suffix work on it. It does not exist yet when the block
    starts; the block must create it. On an exception the temporary file is deleted and the
    exception propagates; ``path`` is left untouched.

    Parameters
    ----------
    path : str or path-like
        The final output file.
    force : bool
        Allow replacing an existing file. Without it the existence check is made on entry and
        again, exclusively, at the final rename.

    Yields
    ------
    Path
        The temporary file to write.

    Raises
    ------
    OutputExistsError
        ``path`` exists (on entry or at the rename) and ``force`` is false.
    RptcalError
        The block finished without creating the temporary file.
    """
    target = ensure_can_write(path, force)
    tmp = _temp_name(target)
    try:
        yield tmp
        if not tmp.exists():
            raise RptcalError(f"{target}: the writer produced no file")
        _fsync(tmp)
        _commit(tmp, target, force)
        _fsync(target.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes, force: bool = False) -> Path:
    """Write bytes to ``path`` atomically (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or path-like
        The output file.
    data : bytes
        The content.
    force : bool
        Allow replacing an existing file.

    Returns
    -------
    Path
        The written file.
    """
    target = Path(path)
    with atomic_write(target, force=force) as tmp:
        tmp.write_bytes(data)
    return target


def atomic_write_text(path: str | os.PathLike, text: str, force: bool = False,
                      encoding: str = "utf-8") -> Path:
    """Write text to ``path`` atomically (see :func:`atomic_write`).

    Parameters
    ----------
    path : str or path-like
        The output file.
    text : str
        The content, written with ``encoding`` and ``\\n`` line ends.
    force : bool
        Allow replacing an existing file.
    encoding : str
        Text encoding.

    Returns
    -------
    Path
        The written file.
    """
    return atomic_write_bytes(path, text.encode(encoding), force=force)
