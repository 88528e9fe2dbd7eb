"""Provenance: input file hashes, the command line and the code revision that made an output."""

from __future__ import annotations

import functools
import hashlib
import os
import shlex
import subprocess
import sys
import threading
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

from rptcal.cores import worker_pool
from rptcal.errors import InputError

PROVENANCE_COLUMNS = ("path", "sha256", "fragment", "command", "creator_version")


@dataclass(frozen=True)
class ProvenanceRow:
    """One input of a fragment or bundle (SPEC §5 ``/provenance``)."""

    path: str
    sha256: str
    fragment: str
    command: str
    creator_version: str

    def as_tuple(self) -> tuple[str, ...]:
        return (self.path, self.sha256, self.fragment, self.command, self.creator_version)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as 64 lowercase hex digits.

    Raises
    ------
    InputError
        If the file does not exist or cannot be read.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:  # file_digest reads into one reused buffer
            h = hashlib.file_digest(fh, "sha256")
    except FileNotFoundError:
        raise InputError(f"{p}: file not found") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None
    return h.hexdigest()


def file_sha256_later(path: str | Path) -> Future[str]:
    """Start :func:`file_sha256` of ``path`` in a background thread and return its future.

    A command that has just read an input (so its bytes are in the page cache) calls this and
    goes on computing; the hash runs in :func:`rptcal.cores.worker_pool`, and ``hashlib``
    releases the GIL while it hashes, so on a machine with a free core it costs little wall
    time. The future's ``result()`` is the digest, or raises the
    :class:`~rptcal.errors.InputError` of :func:`file_sha256`. The hash is of the file as it is
    when the thread reads it, as with :func:`file_sha256` called later.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    concurrent.futures.Future
        Resolves to the 64-hex-digit SHA-256.
    """
    return worker_pool().submit(file_sha256, path)


#: Nice value of the thread of :func:`file_sha256_idle` (the lowest priority) [-].
IDLE_NICE = 19


def file_sha256_idle(path: str | Path) -> Future[str]:
    """:func:`file_sha256` of ``path`` in a thread of its own at the lowest CPU priority.

    For a command that hashes an input while it reads and computes with it: the hash then
    runs on whatever core time the command leaves (the gaps of a multi-threaded read, its
    single-threaded steps, the wait for ``fsync``) instead of taking a core from the read.
    The priority is that of the thread alone (Linux: a thread's nice value is its own;
    elsewhere, or where it cannot be set, the thread runs at the normal priority). The future
    resolves as that of :func:`file_sha256_later` does.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    concurrent.futures.Future
        Resolves to the 64-hex-digit SHA-256, or raises the
        :class:`~rptcal.errors.InputError` of :func:`file_sha256`.
    """
    future: Future[str] = Future()
    future.set_running_or_notify_cancel()

    def run() -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), IDLE_NICE)
        except (AttributeError, OSError):
            pass
        try:
            future.set_result(file_sha256(path))
        except BaseException as exc:  # noqa: BLE001 (handed to whoever waits for it)
            future.set_exception(exc)

    threading.Thread(target=run, name="rptcal-sha256", daemon=True).start()
    return future


def command_line(default: str | None = None) -> str:
    """The command line of this process when it is the ``rptcal`` CLI, else ``default``."""
    exe = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("")
    if exe.name in ("rptcal", "rptcal.exe") or (exe.name == "__main__.py"
                                                 and exe.parent.name == "rptcal"):
        return shlex.join(["rptcal", *sys.argv[1:]])
    return default if default is not None else shlex.join(["python", *sys.argv])


@functools.lru_cache(maxsize=1)
def git_revision() -> str:
    """The git revision of the rptcal source tree (``<sha>`` or ``<sha>-dirty``), or ``""``.

    Found once per process (three ``git`` calls) and cached: every output of a run names the same
    revision.
    """
    here = Path(__file__).resolve().parent
    try:
        top = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel"],
                             capture_output=True, text=True, timeout=5, check=True).stdout.strip()
        if not (Path(top) / "rptcal" / "provenance.py").exists():
            return ""
        sha = subprocess.run(["git", "-C", top, "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", top, "status", "--porcelain", "--", "rptcal"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{sha}-dirty" if dirty else sha


def creator_version() -> str:
    """The rptcal version, with the git revision when running from a checkout."""
    from rptcal import __version__

    rev = git_revision()
    return f"{__version__}+g{rev[:12]}{'-dirty' if rev.endswith('-dirty') else ''}" if rev \
        else __version__
