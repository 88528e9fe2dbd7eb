"""The kernel cache: where compiled kernels live, and the ahead-of-time compiled module.

Kernels (:func:`rptcal.integrator.kernel`) are compiled by numba on their first call and cached on
disk, in a folder named after a hash of every kernel source file, numba's and numpy's versions
(:func:`kernel_cache_dir`), so a change anywhere recompiles everything. Loading them back is
quick, but importing numba and readying its compiler costs some 0.5 s in every process.

The same folder can hold an *ahead-of-time* module (:func:`build_aot`, run by ``rptcal warmup``):
a Python extension compiled with ``numba.pycc`` from the kernels that Python code calls
directly (the entry points of :mod:`rptcal.commands.warmup`), with the very signatures the
just-in-time compiler uses. It depends on numpy only; a process that finds it calls its
functions (:func:`aot_function`) and never imports numba. Building it needs a C compiler; where
there is none, everything works as before from the just-in-time cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import sys
import sysconfig
import threading
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

__all__ = ["AOT_MODULE", "kernel_cache_dir", "kernel_cache_cold", "aot_path", "aot_module",
           "aot_function", "build_aot", "stored_arrays", "package_stamp"]

#: Name of the ahead-of-time compiled extension module.
AOT_MODULE = "rptcal_kernels"

_STATE: dict[str, object] = {}
_AOT_LOCK = threading.Lock()
#: What makes a module a kernel source: it defines kernels (``@kernel``, ``kernel(f)``,
#: ``rk4_kernel(f)``) or extends numba (``numba.extending``: overloads the kernels call).
_KERNEL_SOURCE = re.compile(rb"@kernel\b|\bkernel\(|\brk4_kernel\(|\bnumba\.extending\b")
#: The same patterns as (literal, word boundary before it?, after it?): searched for as literals
#: (:func:`_is_kernel_source`), as fast as ``in``, where the alternation with ``\b`` is not.
_KERNEL_WORDS = ((b"@kernel", False, True), (b"kernel(", True, False), (b"rk4_kernel(", True, False),
                 (b"numba.extending", True, True))
_WORD = frozenset(b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")
#: The kernel machinery (the decorator, the RK4 stepper's source) and the slots of the closed-loop
#: buffers (constants that kernels compile in, no kernel of its own) are kernel sources; this module
#: is not (it names the folder and builds the ahead-of-time module: see _AOT_BUILD).
_ALWAYS = ("integrator.py", "plant_layout.py")
_NEVER = ("kernel_cache.py",)
#: The version of :func:`build_aot`'s settings, part of the module's path: raise it when they
#: change, so that modules built before are not used.
_AOT_BUILD = 4


def package_stamp(name: str) -> bytes:
    """What identifies the installed version of package ``name``, without importing it: its
    version file (``version.py`` or ``_version.py``), else its version attribute."""
    from importlib.util import find_spec

    spec = find_spec(name)
    if spec is not None and spec.origin:
        for file in ("_version.py", "version.py"):
            try:
                return (Path(spec.origin).parent / file).read_bytes()
            except OSError:
                continue
    from importlib import import_module  # pragma: no cover - an unusual installation

    return str(getattr(import_module(name), "__version__", "")).encode()


def kernel_cache_dir() -> str | None:
    """The folder of the compiled kernels, named after a hash of every kernel source file.

    numba checks a cached function against its own source file only, so a kernel that inlines a
    kernel of another module would silently keep the old code after that module changes. Caching
    under a folder keyed by all kernel sources (every rptcal module that defines kernels or
    extends numba, and the kernel machinery), numba's version and numpy's makes any change
    recompile everything (and a change of a module that only calls kernels, nothing). The folder is
    ``rptcal/__pycache__/numba-<hash>`` or, if that is not writable,
    ``~/.cache/rptcal/numba-<hash>`` (under ``NUMBA_CACHE_DIR`` when the user set one); folders of
    older hashes are removed. None when no folder is writable (kernels then compile in memory).
    The name is remembered beside the folder with the sources' file-system signature
    (:func:`_signature`), so a process whose sources are as before reads none of them.
    """
    if "cache_dir" in _STATE:
        return _STATE["cache_dir"]
    import numpy as np

    root = Path(__file__).resolve().parent
    stamp = package_stamp("numba") + b"\0numpy " + np.__version__.encode()
    sources = _source_files(root)
    user = os.environ.get("NUMBA_CACHE_DIR", "")
    parents = [Path(user) / "rptcal"] if user else \
        [root / "__pycache__", Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
         / "rptcal"]
    signature = _signature(stamp, root, sources)
    for parent in parents:        # the name found before for these very files (no file read)
        name = _memo_name(parent, signature)
        if name is not None:
            _STATE["cache_dir"] = str(parent / name)
            return _STATE["cache_dir"]
    digest = hashlib.sha256(stamp)
    for rel, _ in sources:
        path = root / rel
        text = path.read_bytes()
        if hashed_source(path.name, text):
            digest.update(str(path.relative_to(root)).encode() + b"\0" + text)
    name = f"numba-{digest.hexdigest()[:16]}"
    chosen = None
    for parent in parents:
        try:
            (parent / name).mkdir(parents=True, exist_ok=True)
            probe = parent / name / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError:
            continue
        chosen = str(parent / name)
        for old in parent.glob("numba-*"):
            if old.name != name and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        _write_memo(parent, signature, name)
        break
    _STATE["cache_dir"] = chosen
    return chosen


#: The file, beside the kernel folders, that remembers which folder name the source files had,
#: by their sizes, times and inodes (:func:`_signature`).
_MEMO = "numba-sources.txt"


def _source_files(root: Path) -> list[tuple[str, os.stat_result]]:
    """Every ``.py`` file under ``root`` (not in ``__pycache__``) as (path relative to ``root``
    with ``/``, its stat), sorted by path."""
    out: list[tuple[str, os.stat_result]] = []
    stack = [("", str(root))]
    while stack:
        rel, folder = stack.pop()
        with os.scandir(folder) as entries:
            for entry in entries:
                if entry.is_dir(follow_symlinks=True):
                    if entry.name != "__pycache__":          # other processes prune it
                        stack.append((rel + entry.name + "/", entry.path))
                elif entry.name.endswith(".py"):
                    out.append((rel + entry.name, entry.stat()))
    out.sort(key=lambda item: item[0].split("/"))     # as pathlib orders paths: by component
    return out


def _signature(stamp: bytes, root: Path, sources: list[tuple[str, os.stat_result]]) -> str:
    """A hash of the file system's record of every source file: path, size, modification and
    change times in ns, inode (and numba's and numpy's versions). A file written again changes
    its change time even where its contents, size and modification time are kept (``cp -p``,
    ``git archive``), so the same signature means the same files as when the name was computed;
    reading only their metadata costs some 2 ms, reading and hashing them some 15 ms."""
    parts = [f"{rel}\0{st.st_size} {st.st_mtime_ns} {st.st_ctime_ns} {st.st_ino}"
             for rel, st in sources]
    return hashlib.sha256(stamp + b"\0" + str(root).encode() + b"\0"
                          + "\0".join(parts).encode()).hexdigest()


def _memo_name(parent: Path, signature: str) -> str | None:
    """The folder name that ``parent``'s memo gives for ``signature``, if the folder is there and
    writable; None otherwise (no memo, another signature, a malformed memo)."""
    try:
        memo, name = (parent / _MEMO).read_text().split()
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not signature or memo != signature or not name.startswith("numba-") \
            or not os.access(parent / name, os.W_OK | os.X_OK) or not (parent / name).is_dir():
        return None
    return name


def _write_memo(parent: Path, signature: str, name: str) -> None:
    """Remember ``name`` for ``signature`` in ``parent`` (atomically; silently not if it fails)."""
    if not signature:
        return
    tmp = parent / f".{_MEMO}.{os.getpid()}"
    try:
        tmp.write_text(f"{signature} {name}\n")
        os.replace(tmp, parent / _MEMO)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()


def hashed_source(name: str, text: bytes) -> bool:
    """Whether the module file ``name`` (its file name) with the contents ``text`` is part of the
    hash that names the kernel cache folder (:func:`kernel_cache_dir`)."""
    return name in _ALWAYS or (name not in _NEVER and _is_kernel_source(text))


def _is_kernel_source(text: bytes) -> bool:
    """Whether ``_KERNEL_SOURCE`` matches somewhere in ``text`` (the same answer, some ten times
    faster on this package's sources: each pattern's literal is found with ``bytes.find`` and
    its word boundaries checked by hand)."""
    n = len(text)
    for literal, before, after in _KERNEL_WORDS:
        i = text.find(literal)
        while i >= 0:
            j = i + len(literal)
            # \b before a word character: not preceded by one; after one: not followed by one
            if (not before or i == 0 or text[i - 1] not in _WORD) \
                    and (not after or j == n or text[j] not in _WORD):
                return True
            i = text.find(literal, i + 1)
    return False


def aot_path() -> Path | None:
    """Where the ahead-of-time module of the current kernel sources is (or would be)."""
    folder = kernel_cache_dir()
    if folder is None:
        return None
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return Path(folder) / "aot" / f"build{_AOT_BUILD}" / (AOT_MODULE + suffix)


def aot_module():
    """The ahead-of-time module of the current kernel sources, loaded once; None if absent.

    A module that does not load (a numpy it was not built for, a damaged file) counts as
    absent: the kernels are then compiled just in time.
    """
    if "aot" in _STATE:
        return _STATE["aot"]
    with _AOT_LOCK:               # threads calling their first kernels at once load it once
        if "aot" not in _STATE:
            module = None
            path = aot_path()
            if path is not None and path.is_file() and os.environ.get("RPTCAL_AOT", "1") != "0":
                try:
                    module = _load(path)
                except RuntimeError:
                    module = None
            _STATE["aot"] = module
    return _STATE["aot"]


def _load(path: Path):
    """Import the extension module at ``path`` (RuntimeError with the reason if it fails)."""
    import importlib.util

    try:
        spec = importlib.util.spec_from_file_location(AOT_MODULE, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (ImportError, OSError) as exc:
        raise RuntimeError(f"{path.name} does not load: {exc}") from None
    return module


def aot_function(name: str):
    """The function ``name`` (e.g. ``runtime_simulate__closed_loop``) of the ahead-of-time
    module, or None."""
    module = aot_module()
    return None if module is None else getattr(module, name, None)


def kernel_cache_cold(name: str) -> bool:
    """Whether the kernel ``name`` will be compiled on its first call (no cached machine code).

    Cheap: looks for the function in the ahead-of-time module, then for numba's index file of a
    function of that name in the kernel cache folder. False when kernels run interpreted.

    Parameters
    ----------
    name : str
        The kernel's function name, e.g. ``"closed_loop"``.

    Returns
    -------
    bool
    """
    from rptcal.integrator import jit_enabled

    if not jit_enabled():
        return False
    folder = kernel_cache_dir()
    if folder is None:
        return True      # compiled in memory on every run
    module = aot_module()
    if module is not None and any(k.endswith("__" + name) for k in dir(module)):
        return False
    return not any(Path(folder).rglob(f"*.{name}-*.nbi"))


def build_aot(entries, *, compiler_log=None) -> Path:
    """Compile the ahead-of-time module from kernels compiled just in time.

    Parameters
    ----------
    entries : iterable of (Kernel, numba.core.typing.Signature)
        Each kernel (its :attr:`~rptcal.integrator.Kernel.aot_name` is the exported name) with
        the full signature its dispatcher compiled.
    compiler_log : path, optional
        Where the C compiler's output goes (default: discarded).

    Returns
    -------
    Path
        The module, written atomically into the kernel cache folder.

    Raises
    ------
    RuntimeError
        No kernel cache folder, or the compilation failed (no C compiler, …), with the reason.
    """
    import tempfile
    import warnings

    target = aot_path()
    if target is None:
        raise RuntimeError("no writable kernel cache folder")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")       # numba.pycc is pending deprecation
            from numba.pycc import CC
    except ImportError as exc:      # e.g. no setuptools (not in a fresh venv of Python 3.12+)
        raise RuntimeError(f"numba.pycc is not usable here ({exc})") from exc
    target.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=".build-", dir=target.parent))
    try:
        cc = CC(AOT_MODULE, source_module=__name__)
        cc.output_dir = str(build)
        cc.target_cpu = "host"            # the machine this cache belongs to, like the JIT
        cc.use_nrt = False                # as the JIT kernels (rptcal.integrator._jit)
        for k, sig in entries:
            cc.export(k.aot_name, sig)(k.py_func)
        from rptcal.integrator import unwrapped_indexing

        with _redirected_output(compiler_log), unwrapped_indexing(), _gil_released():
            cc.compile()
        built = build / cc.output_file
        if not built.is_file():
            raise RuntimeError(f"the compiler wrote no {cc.output_file}")
        _load(built)                      # a module that does not load is no module
        os.replace(built, target)
    except RuntimeError:
        raise
    except Exception as exc:      # distutils/compiler errors have many types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RuntimeError(f"{type(exc).__name__}: {first}") from exc
    finally:
        shutil.rmtree(build, ignore_errors=True)
    _STATE.pop("aot", None)
    return target


class _gil_released:
    """Context manager: the functions ``numba.pycc`` compiles inside it release the GIL.

    The just-in-time kernels are compiled with ``nogil=True``: their CPython wrapper releases
    the GIL while the machine code runs, so that other threads go on meanwhile (``rptcal
    emulate`` imports its Parquet writer during the closed loop). ``numba.pycc`` builds its
    wrappers from a default ``Flags()``, whose ``release_gil`` is false; inside this manager its
    ``Flags`` sets it. The kernels touch no Python object, so the wrapper may release it.
    Where ``numba.pycc.compiler`` has no ``Flags`` (another numba), nothing is changed and the
    module's functions hold the GIL.
    """

    def __enter__(self):
        from numba.pycc import compiler

        self._module = compiler
        self._saved = getattr(compiler, "Flags", None)
        if self._saved is not None:
            saved = self._saved

            def flags():
                f = saved()
                f.release_gil = True
                return f

            compiler.Flags = flags
        return self

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            self._module.Flags = self._saved


class _redirected_output:
    """Send the C compiler's stdout/stderr (file descriptors 1, 2) to a file or nowhere."""

    def __init__(self, path) -> None:
        self.path = path

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        self.saved = (os.dup(1), os.dup(2))
        self.sink = os.open(self.path if self.path is not None else os.devnull,
                            os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(self.sink, 1)
        os.dup2(self.sink, 2)
        return self

    def __exit__(self, *exc) -> None:
        os.dup2(self.saved[0], 1)
        os.dup2(self.saved[1], 2)
        for fd in (*self.saved, self.sink):
            os.close(fd)


def stored_arrays(kind: str, key: str, compute, *, depends: tuple[str, ...] = ()
                  ) -> dict[str, np.ndarray]:
    """Arrays computed once and kept in the kernel cache folder, looked up by ``key``.

    For set-up results the runtime would otherwise recompute in every process with a heavy
    library (the load observer's Riccati solution needs scipy.linalg, some 0.25 s to import).
    The folder is keyed by the kernel sources, so a change of the code that computes them
    starts afresh; ``depends`` names packages whose version is part of the key too. Stored as
    ``.npz`` (no pickles), written atomically; a damaged file is recomputed.

    Parameters
    ----------
    kind : str
        What is stored (a file-name prefix), e.g. ``"observer"``.
    key : str
        The inputs, exactly (e.g. the ``repr`` of a tuple of floats).
    compute : callable
        ``compute() -> dict[str, numpy.ndarray]`` (numeric arrays).
    depends : tuple of str
        Packages the result depends on (``("scipy",)``).

    Returns
    -------
    dict of str to numpy.ndarray
        The arrays (as computed, or bit for bit as stored).
    """
    import numpy as np

    folder = kernel_cache_dir()
    if folder is None:
        return compute()
    digest = hashlib.sha256(key.encode())
    for name in depends:
        digest.update(b"\0" + name.encode() + b"\0" + package_stamp(name))
    path = Path(folder) / "stored" / f"{kind}-{digest.hexdigest()[:32]}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, KeyError):
        pass
    arrays = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass       # a read-only cache: computed again next time
    return arrays
