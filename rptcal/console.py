"""Human output on stderr: information, warnings and progress (stdout is reserved for ``--json``)."""

from __future__ import annotations

import sys
import time

_quiet = False


def set_quiet(quiet: bool) -> None:
    """Silence :func:`info` and :func:`progress` (warnings still show)."""
    global _quiet
    _quiet = quiet


def info(message: str) -> None:
    """Print one line of human information on stderr."""
    if not _quiet:
        print(message, file=sys.stderr, flush=True)


def warn(message: str) -> None:
    """Print one line ``warning: …`` on stderr."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


class Progress:
    """A minimal progress display on stderr for long work.

    Parameters
    ----------
    label : str
        What is being done.
    total : int
        Number of steps.
    """

    def __init__(self, label: str, total: int) -> None:
        self.label = label
        self.total = max(int(total), 1)
        self.done = 0
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if _quiet:
            return
        if self._tty and (now - self._last > 0.2 or self.done >= self.total):
            pct = 100.0 * self.done / self.total
            print(f"\r{self.label}: {self.done}/{self.total} ({pct:.0f} %)", end="",
                  file=sys.stderr, flush=True)
            self._last = now

    def close(self) -> None:
        if _quiet:
            return
        if self._tty:
            print("", file=sys.stderr, flush=True)
        else:
            print(f"{self.label}: {self.done}/{self.total} done", file=sys.stderr, flush=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
