"""A C export called from Python: compile it into a shared library and step it through ctypes.

For checking an export against the Python step on the same inputs (the equivalence test) and for
timing it; on the target the sources are compiled by its own toolchain (``README.md`` of the
export). Needs a C compiler (``$CC`` or ``cc``).

>>> lib = build_shared_library("build/c-export", "/tmp/x/librptcal.so")   # doctest: +SKIP
>>> emu = CEmulator(lib, "pump", 5.0)                                      # doctest: +SKIP
>>> emu.reset(120.0, 114.0, bumpless=True)                                 # doctest: +SKIP
>>> out = emu.step(120.0, 114.0)                                           # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from rptcal.codegen.c_export import LIBRARY_SOURCES, MODE_INDEX
from rptcal.errors import ComputationError, InputError

__all__ = ["OUTPUT_FIELDS", "find_compiler", "build_shared_library", "CEmulator"]

#: The fields of ``rptcal_output``, in order (those of ``emulator_step_measured``'s tuple).
OUTPUT_FIELDS = ("tau_set1", "tau_set2", "Q", "lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1",
                 "eta2", "h1", "h2", "tau_h1", "tau_h2", "tau_r1", "tau_r2", "domega1",
                 "domega2", "inside", "fault", "extrapolated")
#: Flags of the shared-library build (the Makefile's warnings, position-independent code).
SHARED_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra",
                "-pedantic")


class _Output(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in OUTPUT_FIELDS[:18]] + \
               [(n, ctypes.c_int) for n in OUTPUT_FIELDS[18:]]


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` (its first word) or ``cc`` on the PATH; None when absent."""
    name = (os.environ.get("CC") or "cc").split()[0]
    return shutil.which(name)


def build_shared_library(folder: str | os.PathLike, out: str | os.PathLike, *,
                         compiler: str | None = None, flags=SHARED_FLAGS) -> Path:
    """Compile the step of a C export into a shared library.

    Parameters
    ----------
    folder : path
        The export folder (``rptcal bundle export … --format c -o FOLDER``).
    out : path
        The library to write (``.so``, ``.dylib``).
    compiler : str, optional
        The compiler (default :func:`find_compiler`).
    flags : sequence of str
        Compiler flags.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        No compiler.
    ComputationError
        The compiler failed or warned (its output is in the message).
    """
    cc = compiler or find_compiler()
    if cc is None:
        raise InputError("no C compiler (set CC or install cc)")
    folder = Path(folder)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, *flags, *(str(folder / s) for s in LIBRARY_SOURCES), "-o", str(out), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0 or done.stderr.strip():
        raise ComputationError(f"{folder}: {' '.join(cmd[:1])} failed or warned: "
                               f"{done.stderr.strip()[:2000]}")
    return out


def _config_value(folder: Path, name: str) -> int:
    text = (folder / "rptcal_config.h").read_text(encoding="utf-8")
    m = re.search(rf"^#define {name} (\d+)$", text, re.MULTILINE)
    if m is None:
        raise InputError(f"{folder / 'rptcal_config.h'}: no {name}")
    return int(m.group(1))


class CEmulator:
    """One ``rptcal_emulator`` of a compiled export, called like :class:`rptcal.runtime.Emulator`.

    Parameters
    ----------
    library : path
        The shared library (:func:`build_shared_library`).
    mode : {"pump", "turbine"}
        Operating mode.
    fallhead : float
        Δh [m].
    folder : path, optional
        The export folder: the buffer sizes of :attr:`P` and :attr:`S` from its
        ``rptcal_config.h``; default: from ``rptcal_sizeof()`` with the struct layout of an
        LP64 target (two double arrays, then ``int``, ``double``, ``int``, padded to 8 bytes).

    Attributes
    ----------
    P, S : numpy.ndarray
        Views of the struct's parameter and state buffers.
    """

    def __init__(self, library: str | os.PathLike, mode: str, fallhead: float, *,
                 folder: str | os.PathLike | None = None) -> None:
        lib = ctypes.CDLL(str(library))
        self._lib = lib
        d, i, p, vp = ctypes.c_double, ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.c_void_p
        lib.rptcal_init.argtypes = [vp, i, d]
        lib.rptcal_reset.argtypes = [vp, d, d, i]
        lib.rptcal_step.argtypes = [vp, d, d, p, p, ctypes.POINTER(_Output)]
        lib.rptcal_step.restype = None
        lib.rptcal_release.argtypes = [vp]
        lib.rptcal_release.restype = None
        lib.rptcal_fault.argtypes = [vp]
        lib.rptcal_bundle_sha256.restype = ctypes.c_char_p
        lib.rptcal_options_json.restype = ctypes.c_char_p
        lib.rptcal_dt.restype = d
        lib.rptcal_sizeof.restype = ctypes.c_size_t
        size = int(lib.rptcal_sizeof())
        self._mem = np.zeros(-(-size // 8), dtype=np.float64)      # 8-byte aligned
        self._ptr = ctypes.c_void_p(self._mem.ctypes.data)
        if folder is not None:
            p_size = _config_value(Path(folder), "RPTCAL_P_SIZE")
            s_size = _config_value(Path(folder), "RPTCAL_S_SIZE")
        else:
            from rptcal.runtime.step import ES_SIZE

            s_size = ES_SIZE
            p_size = (size - 24) // 8 - s_size
        self.P = self._mem[:p_size]
        self.S = self._mem[p_size:p_size + s_size]
        if mode not in MODE_INDEX:
            raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
        rc = lib.rptcal_init(self._ptr, MODE_INDEX[mode], float(fallhead))
        if rc != 0:
            raise InputError(f"{library}: rptcal_init({mode}, {fallhead!r}) = {rc}")
        self._out = _Output()
        self._pout = ctypes.pointer(self._out)
        self._two = (ctypes.c_double * 2)()
        self._two_b = (ctypes.c_double * 2)()

    @property
    def sha256(self) -> str:
        """The bundle's content_sha256 compiled into the library."""
        return self._lib.rptcal_bundle_sha256().decode()

    @property
    def options_json(self) -> str:
        """The runtime options of the export (JSON)."""
        return self._lib.rptcal_options_json().decode()

    @property
    def dt(self) -> float:
        """The sample time [s]."""
        return float(self._lib.rptcal_dt())

    def init(self, mode: str | int, fallhead: float) -> int:
        """``rptcal_init`` again (a mode name or the C constant); returns its code."""
        m = MODE_INDEX.get(mode, -1) if isinstance(mode, str) else int(mode)
        return int(self._lib.rptcal_init(self._ptr, m, float(fallhead)))

    def reset(self, omega1: float, omega2: float, *, bumpless: bool = False) -> int:
        """``rptcal_reset``; 1 when the speeds have a steady flow at a described point."""
        return int(self._lib.rptcal_reset(self._ptr, float(omega1), float(omega2),
                                          1 if bumpless else 0))

    def step(self, omega1: float, omega2: float, tau_shaft=None, theta=None) -> tuple:
        """``rptcal_step``: the 21 outputs as a tuple (order :data:`OUTPUT_FIELDS`)."""
        ts = th = None
        if tau_shaft is not None:
            self._two[0], self._two[1] = float(tau_shaft[0]), float(tau_shaft[1])
            ts = self._two
        if theta is not None:
            self._two_b[0], self._two_b[1] = float(theta[0]), float(theta[1])
            th = self._two_b
        self._lib.rptcal_step(self._ptr, float(omega1), float(omega2), ts, th, self._pout)
        o = self._out
        return tuple(getattr(o, n) for n in OUTPUT_FIELDS)

    def release(self) -> None:
        """``rptcal_release``."""
        self._lib.rptcal_release(self._ptr)

    @property
    def fault(self) -> int:
        """``rptcal_fault``."""
        return int(self._lib.rptcal_fault(self._ptr))
