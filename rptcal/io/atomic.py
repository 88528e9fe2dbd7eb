"""Atomic writes and the no-overwrite-without-``--force`` rule (SPEC §4).

Every output of rptcal is written to a temporary file in the folder of the final output and then
renamed onto it, so a failed or interrupted run never leaves a partial file under the output name.
Without ``force`` the final rename is exclusive (a hard link, which fails if the name exists), so a
file that another process created meanwhile is never overwritten either.

A temporary name carries the writer's process id (``.run.4711-3f9a1c2b.tmp.h5``). A run that is
killed (SIGKILL, power loss) cannot delete its temporary file; the next write of the same output
removes the temporary files of that output whose process is gone (:func:`clean_stale_temps`).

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
import re
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

from rptcal.errors import InputError, OutputExistsError, RptcalError

__all__ = ["ensure_can_write", "atomic_write", "atomic_write_text", "atomic_write_bytes",
           "atomic_dir", "clean_stale_temps"]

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
    _make_parent(target)
    return target


def _make_parent(target: Path) -> None:
    """Create the folder of ``target``; InputError naming it when that is impossible."""
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise InputError(f"{target}: cannot create the output folder ({parent} is not a folder)"
                         ) from exc
    except OSError as exc:
        raise InputError(f"{target}: cannot create the output folder {parent} "
                         f"({exc.strerror or exc})") from exc


def _split_suffix(target: Path) -> tuple[str, str]:
    """``(stem, suffix)`` of a target's name as used in its temporary names (the last suffix)."""
    suffix = "".join(target.suffixes[-1:])
    stem = target.name[: len(target.name) - len(suffix)] if suffix else target.name
    return stem, suffix


def _temp_name(target: Path) -> Path:
    """A fresh hidden name beside ``target`` that keeps its suffix (``.run.4711-3f9a1c2b.tmp.h5``).

    The middle part is the writer's process id and a random token, so that a later run can tell
    the temporary file of a killed run from that of a run still writing.
    """
    stem, suffix = _split_suffix(target)
    for _ in range(100):
        candidate = target.with_name(f".{stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{suffix}")
        if not (candidate.exists() or candidate.is_symlink()):
            return candidate
    raise RptcalError(f"{target}: cannot find a free temporary file name")  # pragma: no cover


def _pid_alive(pid: int) -> bool:
    """True when a process ``pid`` exists (or may exist: we are not allowed to ask)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def clean_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files (or folders) of earlier, killed writes of ``path``.

    A temporary name of ``path`` is ``.STEM.PID-TOKEN.tmpSUFFIX`` (see :func:`_temp_name`); it
    is stale when process PID no longer exists. Names without a process id (written by an older
    rptcal, ``.STEM.TOKEN.tmpSUFFIX``, and the ``.NAME.old`` folder of an older report) are
    stale too. Temporary files of a write still under way are kept.

    Parameters
    ----------
    path : str or path-like
        The output whose stale temporary files to remove.

    Returns
    -------
    list of Path
        The removed files and folders.
    """
    target = Path(path)
    stem, suffix = _split_suffix(target)
    pattern = re.compile(rf"^\.{re.escape(stem)}\.(?:(\d+)-)?[0-9a-z_]{{8}}\.tmp"
                         rf"{re.escape(suffix)}$")
    old_report = f".{target.name}.old"
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry.name)
        if m is None and entry.name != old_report:
            continue
        if m is not None and m.group(1) is not None and _pid_alive(int(m.group(1))):
            continue
        p = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(p)
            else:
                p.unlink()
        except OSError:
            continue
        removed.append(p)
    if removed:
        from rptcal.console import info

        info(f"{target}: removed {len(removed)} stale temporary file(s) of an interrupted run "
             f"({removed[0].name})")
    return removed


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
    clean_stale_temps(target)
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


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Write a folder atomically: yield an empty temporary folder, rename it onto ``path``.

    The temporary folder lies beside ``path`` (``.NAME.PID-TOKEN.tmp``). On success an existing
    ``path`` (only with ``force``) is first renamed aside, then the new folder takes its name and
    the old one is deleted; on an exception the temporary folder is deleted and ``path`` is left
    untouched. Whether ``path`` may be replaced at all (an earlier output of the same command)
    is the caller's check (:func:`rptcal.commands.outputs.check_output_folder`).

    Parameters
    ----------
    path : str or path-like
        The final output folder.
    force : bool
        Allow replacing an existing folder.

    Yields
    ------
    Path
        The temporary folder to fill.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is false.
    InputError
        ``path`` is a file, or its parent folder cannot be created.
    """
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise InputError(f"{target}: the output folder is a file; choose another output")
    if (target.exists() or target.is_symlink()) and not force:
        raise OutputExistsError(_exists_message(target))
    _make_parent(target)
    clean_stale_temps(target)
    tmp = _temp_name(target)
    tmp.mkdir()
    try:
        yield tmp
        if target.exists() or target.is_symlink():
            if not force:
                raise OutputExistsError(_exists_message(target))
            aside = _temp_name(target)
            os.rename(target, aside)
            try:
                os.rename(tmp, target)
            except OSError as exc:
                os.rename(aside, target)
                raise InputError(f"{target}: cannot write the output ({exc.strerror or exc})"
                                 ) from exc
            shutil.rmtree(aside, ignore_errors=True)
        else:
            try:
                os.rename(tmp, target)
            except OSError as exc:
                raise InputError(f"{target}: cannot write the output ({exc.strerror or exc})"
                                 ) from exc
        _fsync(target.parent)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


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
