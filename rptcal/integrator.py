"""The one fixed-step integrator of rptcal.

Every time-stepping model (the emulator's plant, the hydraulic-setup reference model, the synthetic
reference rig) advances its state with :func:`rk4_step`, so that no two copies of a loop drift apart.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Derivative = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """Advance ``dx/dt = f(t, x)`` by one classical Runge–Kutta step.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` with ``x`` a 1-D float array [state units / s].
    t : float
        Time at the start of the step [s].
    x : numpy.ndarray
        State at ``t`` [state units].
    dt : float
        Step [s].

    Returns
    -------
    numpy.ndarray
        State at ``t + dt`` [state units].
    """
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(f: Derivative, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Integrate ``dx/dt = f(t, x)`` on the time grid ``t`` with :func:`rk4_step`.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt``.
    x0 : numpy.ndarray
        Initial state at ``t[0]``.
    t : numpy.ndarray
        Strictly increasing time grid [s].

    Returns
    -------
    numpy.ndarray
        States, shape ``(len(t), len(x0))``.
    """
    x = np.asarray(x0, dtype=float).copy()
    out = np.empty((len(t), x.size))
    out[0] = x
    for i in range(1, len(t)):
        x = rk4_step(f, float(t[i - 1]), x, float(t[i] - t[i - 1]))
        out[i] = x
    return out


# --- compiled kernels -----------------------------------------------------------------------------
# The emulator runtime (rptcal.runtime) runs its per-step models as *kernels*: plain functions on
# floats and flat buffers, compiled with numba when it is installed and run as plain Python when it
# is not (or when the environment variable RPTCAL_JIT is "0"). One code path either way.

_JIT_STATE: dict[str, object] = {}


def _numba_njit():
    """numba's ``njit`` if numba is importable and not disabled by ``RPTCAL_JIT=0``, else None."""
    if "njit" not in _JIT_STATE:
        import os

        njit = None
        if os.environ.get("RPTCAL_JIT", "1").strip().lower() not in ("0", "false", "no", "off"):
            try:
                from numba import njit
            except ImportError:  # pragma: no cover - depends on the environment
                njit = None
        _JIT_STATE["njit"] = njit
    return _JIT_STATE["njit"]


def _kernel_cache_dir() -> str | None:
    """The folder of the compiled kernels, named after a hash of every kernel source file.

    numba checks a cached function against its own source file only, so a kernel that inlines a
    kernel of another module would silently keep the old code after that module changes. Caching
    under a folder keyed by all kernel sources (every rptcal module that uses :func:`kernel`)
    makes any change recompile everything. The folder is ``rptcal/__pycache__/numba-<hash>`` or,
    if that is not writable, ``~/.cache/rptcal/numba-<hash>`` (under ``NUMBA_CACHE_DIR`` when the
    user set one); folders of older hashes are removed.
    """
    if "cache_dir" in _JIT_STATE:
        return _JIT_STATE["cache_dir"]
    import hashlib
    import os
    import shutil
    from pathlib import Path

    import numba

    root = Path(__file__).resolve().parent
    digest = hashlib.sha256(numba.__version__.encode())
    sources = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d != "__pycache__"]      # other processes prune it
        sources += [Path(folder) / f for f in files if f.endswith(".py")]
    for path in sorted(sources):
        text = path.read_bytes()
        if b"kernel" in text:
            digest.update(str(path.relative_to(root)).encode() + b"\0" + text)
    name = f"numba-{digest.hexdigest()[:16]}"
    user = os.environ.get("NUMBA_CACHE_DIR", "")
    parents = [Path(user) / "rptcal"] if user else \
        [root / "__pycache__", Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
         / "rptcal"]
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
        break
    _JIT_STATE["cache_dir"] = chosen
    return chosen


def kernel(fn):
    """Decorate a per-step kernel: numba ``njit(cache=True)`` when available, else ``fn`` itself.

    A kernel works on Python floats, ints and flat float buffers (indexing only, no numpy calls),
    so the same source runs compiled or interpreted. Buffers must come from :func:`kernel_buffer`.
    Compiled kernels are cached on disk (see :func:`_kernel_cache_dir`), so only the first run
    after a change pays the compilation.

    Parameters
    ----------
    fn : callable
        The kernel function.

    Returns
    -------
    callable
        The compiled dispatcher or ``fn``.
    """
    njit = _numba_njit()
    if njit is None:
        return fn
    from numba.core import config

    cache_dir = _kernel_cache_dir()
    saved = config.CACHE_DIR
    if cache_dir is not None:
        config.CACHE_DIR = cache_dir     # read once, when the dispatcher is made
    try:
        # no writable cache folder: compile in memory (numba would refuse cache=True)
        return njit(cache=cache_dir is not None, nogil=True)(fn)
    finally:
        config.CACHE_DIR = saved


def kernel_cache_cold(name: str) -> bool:
    """Whether the kernel ``name`` will be compiled on its first call (no cached machine code).

    Cheap: looks for numba's index file of a function of that name in the kernel cache folder
    (:func:`_kernel_cache_dir`). False when kernels run interpreted.

    Parameters
    ----------
    name : str
        The kernel's function name, e.g. ``"closed_loop"``.

    Returns
    -------
    bool
    """
    if _numba_njit() is None:
        return False
    from pathlib import Path

    folder = _kernel_cache_dir()
    if folder is None:
        return True      # compiled in memory on every run
    return not any(Path(folder).rglob(f"*.{name}-*.nbi"))


def kernel_backend() -> str:
    """``"numba"`` if kernels are compiled, ``"python"`` if they run interpreted."""
    return "numba" if _numba_njit() is not None else "python"


def kernel_buffer(values) -> np.ndarray | list:
    """A flat float buffer for kernels: a float64 array (numba) or a list of floats (Python).

    Parameters
    ----------
    values : array_like
        The initial values.

    Returns
    -------
    numpy.ndarray or list
        Contiguous float64 array when kernels are compiled, else a list of Python floats (list
        indexing is several times faster than numpy scalar indexing in interpreted code).
    """
    arr = np.ascontiguousarray(np.asarray(values, dtype=float).ravel())
    return arr if _numba_njit() is not None else arr.tolist()


def rk4_kernel(f):
    """The kernel form of :func:`rk4_step`: one RK4 step of ``dx/dt = f`` on a flat buffer.

    For models that advance a few states every millisecond (the emulator's water column, the
    emulator-rig plant, the hydraulic-setup reference model). The returned kernel
    ``step(t, dt, P, S, xo, n, wo)`` advances the state ``S[xo:xo+n]`` in place with the classical
    Runge–Kutta formula of :func:`rk4_step`, using ``S[wo:wo+5n]`` as scratch (k1…k4 and the stage
    state), so a step allocates nothing and the same code runs on a numba array or a Python list.
    Inputs held over the step (zero-order hold) live in ``S`` or ``P`` where ``f`` finds them.
    The stepper is specialised for ``f`` (a direct call, which numba can cache) and made once per
    derivative function and process.

    Parameters
    ----------
    f : kernel
        ``f(t, S, xo, P, do)``: writes dx/dt of the state ``S[xo:xo+n]`` at time ``t`` [s] into
        ``S[do:do+n]`` [state units / s].

    Returns
    -------
    callable
        ``step(t, dt, P, S, xo, n, wo)``: t the time at the start of the step [s], dt the step
        [s], P the parameter buffer (passed to ``f``), S the state buffer, xo the offset of the
        state, n the number of states, wo the offset of the 5·n scratch slots.
    """
    key = ("rk4", f)
    if key not in _JIT_STATE:

        def step(t, dt, P, S, xo, n, wo):
            k1 = wo
            k2 = wo + n
            k3 = wo + 2 * n
            k4 = wo + 3 * n
            xt = wo + 4 * n
            h = 0.5 * dt
            f(t, S, xo, P, k1)
            for i in range(n):
                S[xt + i] = S[xo + i] + h * S[k1 + i]
            f(t + h, S, xt, P, k2)
            for i in range(n):
                S[xt + i] = S[xo + i] + h * S[k2 + i]
            f(t + h, S, xt, P, k3)
            for i in range(n):
                S[xt + i] = S[xo + i] + dt * S[k3 + i]
            f(t + dt, S, xt, P, k4)
            c = dt / 6.0
            for i in range(n):
                S[xo + i] = S[xo + i] + c * (S[k1 + i] + 2.0 * S[k2 + i] + 2.0 * S[k3 + i]
                                             + S[k4 + i])

        _JIT_STATE[key] = kernel(step)
    return _JIT_STATE[key]
