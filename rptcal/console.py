"""Human output on stderr: information, warnings and progress (stdout is reserved for ``--json``).

Library code prints only through this module. Every warning is also recorded, so that a
command's ``--json`` summary can list them (:func:`recorded_warnings`).
"""

from __future__ import annotations

import sys
import time

_quiet = False
_warnings: list[str] = []

#: Seconds between two progress lines when stderr is not a terminal (CI, a log file).
LOG_INTERVAL = 10.0


def set_quiet(quiet: bool) -> None:
    """Silence :func:`info` and :func:`progress` (warnings still show)."""
    global _quiet
    _quiet = quiet


def is_quiet() -> bool:
    """Whether :func:`set_quiet` silenced the information and progress lines."""
    return _quiet


def info(message: str) -> None:
    """Print one line of human information on stderr."""
    if not _quiet:
        print(message, file=sys.stderr, flush=True)


def warn(message: str) -> None:
    """Print one line ``warning: …`` on stderr (and record it, see :func:`recorded_warnings`)."""
    _warnings.append(message)
    print(f"warning: {message}", file=sys.stderr, flush=True)


def recorded_warnings(clear: bool = False) -> list[str]:
    """The warnings printed since the last clearing, in order (without the ``warning:`` prefix).

    Parameters
    ----------
    clear : bool
        Forget them afterwards.

    Returns
    -------
    list of str
    """
    out = list(_warnings)
    if clear:
        _warnings.clear()
    return out


def clear_warnings() -> None:
    """Forget the recorded warnings (at the start of a command)."""
    _warnings.clear()


class Progress:
    """A minimal progress display on stderr for long work.

    On a terminal the line is redrawn in place (at most every 0.2 s); on anything else (CI, a
    log file) a line ``label: done/total (pct %)`` is printed every :data:`LOG_INTERVAL` seconds,
    and a last one when the work ends.

    Parameters
    ----------
    label : str
        What is being done.
    total : int
        Number of steps.
    interval : float, optional
        Seconds between lines on a non-terminal stderr [default: :data:`LOG_INTERVAL`].
    """

    def __init__(self, label: str, total: int, *, interval: float | None = None) -> None:
        self.label = label
        self.total = max(int(total), 1)
        self.done = 0
        self._tty = sys.stderr.isatty()
        self._interval = LOG_INTERVAL if interval is None else float(interval)
        self._start = time.monotonic()
        self._last = 0.0 if self._tty else self._start
        self._closed = False

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more steps done (and show it when it is time to)."""
        self.done += n
        now = time.monotonic()
        if _quiet:
            return
        pct = 100.0 * min(self.done, self.total) / self.total
        if self._tty:
            if now - self._last > 0.2 or self.done >= self.total:
                print(f"\r{self.label}: {self.done}/{self.total} ({pct:.0f} %)", end="",
                      file=sys.stderr, flush=True)
                self._last = now
        elif now - self._last >= self._interval and self.done < self.total:
            print(f"{self.label}: {self.done}/{self.total} ({pct:.0f} %, "
                  f"{now - self._start:.0f} s)", file=sys.stderr, flush=True)
            self._last = now

    def close(self) -> None:
        """End the display (a final line)."""
        if _quiet or self._closed:
            return
        self._closed = True
        if self._tty:
            print("", file=sys.stderr, flush=True)
        else:
            print(f"{self.label}: {self.done}/{self.total} done "
                  f"({time.monotonic() - self._start:.1f} s)", file=sys.stderr, flush=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
