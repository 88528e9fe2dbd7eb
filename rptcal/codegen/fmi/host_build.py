"""The FMU's binary for the host platform: the C compiler, the FMI 2.0 headers, the build.

An FMI 2.0 FMU carries its shared library as ``binaries/<platform>/<modelIdentifier>.<ext>``
(FMI 2.0 §2.3: ``linux64`` ``.so``, ``darwin64`` ``.dylib``, ``win64`` ``.dll`` and their 32-bit
forms). The library is built from the FMU's own ``sources/`` with the C compiler of the machine:
``$CC`` or ``cc`` (a GCC- or Clang-compatible driver), C99, ``-O2 -ffp-contract=off`` (as the C
export's Makefile: no fused multiply-adds, so that the step rounds like the Python kernels),
position independent, only the ``fmi2*`` functions exported. The FMI 2.0 headers are the
standard's as shipped with FMPy when it is installed, else rptcal's rendering of them
(``host/fmi2Functions.h``); neither is put into the FMU (an importing tool brings its own).
"""

from __future__ import annotations

import importlib.util
import os
import platform
import shlex
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["HOST_HEADERS", "BuildError", "host_platform", "find_compiler", "fmi2_headers",
           "build_shared_library"]

#: rptcal's own FMI 2.0 header, for a host build without the standard's headers.
HOST_HEADERS = Path(__file__).with_name("host")
#: Seconds a compiler run may take.
COMPILE_TIMEOUT = 600.0


class BuildError(Exception):
    """The host binary could not be built (the message is one line)."""


def host_platform() -> tuple[str, str] | None:
    """The FMI 2.0 platform folder and shared-library suffix of this machine.

    Returns
    -------
    (str, str) or None
        E.g. ``("linux64", ".so")``; None on a system FMI 2.0 names no folder for.
    """
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    if system == "Windows":
        return f"win{bits}", ".dll"
    return None


def find_compiler(compiler: str | None = None) -> tuple[list[str] | None, str]:
    """The C compiler command, or None with the name that was looked for.

    Parameters
    ----------
    compiler : str, optional
        A compiler command (``"gcc"``, ``"clang -target …"``); default ``$CC``, else ``cc``.

    Returns
    -------
    (list of str or None, str)
        The command split into words with its program resolved, or None when the program is not
        found; and the command as it was given (for messages).
    """
    given = compiler if compiler is not None else os.environ.get("CC") or "cc"
    words = shlex.split(given)
    if not words:
        return None, given
    program = shutil.which(words[0])
    if program is None:
        return None, given
    return [program, *words[1:]], given


def fmi2_headers() -> tuple[Path, str]:
    """The folder with ``fmi2Functions.h`` to build with, and where it comes from.

    Returns
    -------
    (Path, str)
        FMPy's copy of the standard's headers when FMPy is installed (``"FMPy"``), else
        :data:`HOST_HEADERS` (``"rptcal"``).
    """
    spec = importlib.util.find_spec("fmpy")
    if spec is not None and spec.origin:
        folder = Path(spec.origin).parent / "c-code"
        if (folder / "fmi2Functions.h").is_file():
            return folder, "FMPy"
    return HOST_HEADERS, "rptcal"


def build_shared_library(compiler: Sequence[str], sources_dir: Path, c_files: Sequence[str],
                         include_dir: Path, out: Path) -> None:
    """Compile and link the FMU's sources into one shared library.

    Parameters
    ----------
    compiler : sequence of str
        The compiler command (:func:`find_compiler`).
    sources_dir : Path
        The FMU's ``sources/`` folder (on the include path).
    c_files : sequence of str
        The C files to compile, relative to ``sources_dir``.
    include_dir : Path
        The folder with the FMI 2.0 headers.
    out : Path
        The library to write.

    Raises
    ------
    BuildError
        The compiler failed (its first error line in the message) or did not finish in time.
    """
    system = platform.system()
    # no contraction into fused multiply-adds: the step then rounds like the Python kernels
    flags = ["-std=c99", "-O2", "-ffp-contract=off", "-shared"]
    if system != "Windows":
        flags += ["-fPIC", "-fvisibility=hidden"]
    cmd = [*compiler, *flags, "-I", str(sources_dir), "-I", str(include_dir),
           *(str(sources_dir / f) for f in c_files), "-o", str(out), "-lm"]
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT,
                             check=False)
    except subprocess.TimeoutExpired:
        raise BuildError(f"{compiler[0]}: did not finish within {COMPILE_TIMEOUT:g} s") from None
    except OSError as exc:
        raise BuildError(f"{compiler[0]}: cannot run ({exc.strerror or exc})") from None
    if res.returncode != 0 or not out.is_file():
        lines = [ln.strip() for ln in (res.stderr + res.stdout).splitlines() if ln.strip()]
        first = next((ln for ln in lines if "error" in ln.lower()), lines[0] if lines else "")
        raise BuildError(f"{compiler[0]} failed (exit {res.returncode}): {first}")
