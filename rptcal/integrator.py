"""The one fixed-step integrator of rptcal.

Every time-stepping model (the emulator's plant, the hydraulic-setup reference model, the synthetic
reference rig) advances its state with :func:`rk4_step`, so that no two copies of a loop drift apart.
"""

from __future__ import annotations

import threading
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
#
# A kernel is compiled when it is first called, not when its module is imported: importing numba
# and readying its compiler costs some 0.5 s, which a process that finds its kernels ahead-of-time
# compiled (``rptcal warmup``, :mod:`rptcal.kernel_cache`) never pays.

_JIT_STATE: dict[str, object] = {}
_LOCK = threading.RLock()
_CONFIG_LOCK = threading.Lock()


def jit_enabled() -> bool:
    """Whether kernels are compiled: numba is installed and ``RPTCAL_JIT`` is not ``"0"``.

    Cheap: looks for numba without importing it.
    """
    if "jit" not in _JIT_STATE:
        import os
        from importlib.util import find_spec

        off = os.environ.get("RPTCAL_JIT", "1").strip().lower() in ("0", "false", "no", "off")
        _JIT_STATE["jit"] = not off and find_spec("numba") is not None
    return bool(_JIT_STATE["jit"])


def _numba_njit():
    """numba's ``njit`` if kernels are compiled (imports numba), else None."""
    if "njit" not in _JIT_STATE:
        njit = None
        if jit_enabled():
            try:
                from numba import njit
            except ImportError:  # pragma: no cover - a broken numba installation
                njit = None
                _JIT_STATE["jit"] = False
        _JIT_STATE["njit"] = njit
    return _JIT_STATE["njit"]


class Kernel:
    """A compiled kernel as :func:`kernel` returns it: called like the function it wraps.

    On its first call the kernel binds to its implementation: the function of the ahead-of-time
    compiled module (:func:`rptcal.kernel_cache.aot_function`) when that module is in the kernel
    cache and exports it, else the numba dispatcher (``njit(cache=True, nogil=True,
    _nrt=False, no_cfunc_wrapper=True)``, made then; :attr:`dispatcher`). Later calls go
    straight to it. Other kernels that call this one are compiled against the dispatcher (numba
    types the object by ``_numba_type_``), so the code is the same whichever way a kernel is
    reached. Each kernel has its own subclass (that is where the bound implementation lives).

    Attributes
    ----------
    py_func : callable
        The Python function.
    """

    __slots__ = ()
    py_func: Callable = None          # set on each kernel's own subclass
    aot_name: str | None = None       # its name in the ahead-of-time module (None: not exported)
    _reduce: tuple = ()

    def __call__(self, *args):
        return _bind(type(self))(*args)

    @property
    def dispatcher(self):
        """The numba dispatcher (made, and numba imported, on first use)."""
        return _dispatcher(type(self))

    @property
    def _numba_type_(self):
        # what numba's typeof() returns for this object: the dispatcher's type
        return self.dispatcher._numba_type_

    def __reduce__(self):
        return self._reduce

    def __repr__(self) -> str:
        return f"<kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


# The lock only guards setting a kernel class's attributes, never a call into numba or an
# import (numba types a kernel by _numba_type_ while it holds its own compiler lock): two threads
# may each make a dispatcher or look up the module, and the first to finish is kept.

def _dispatcher(cls):
    found = cls.__dict__.get("_numba_dispatcher")
    if found is None:
        made = _jit(cls.py_func)
        with _LOCK:
            found = cls.__dict__.get("_numba_dispatcher")
            if found is None:
                cls._numba_dispatcher = found = made
    return found


def _bind(cls):
    """The implementation of a kernel class, bound as its ``__call__`` from now on."""
    impl = cls.__dict__.get("_impl")
    if impl is None:
        found = None
        if cls.aot_name is not None:
            from rptcal.kernel_cache import aot_function

            found = aot_function(cls.aot_name)
        if found is None:
            found = _dispatcher(cls)
        with _LOCK:
            impl = cls.__dict__.get("_impl")
            if impl is None:
                cls._impl = impl = found
                cls.__call__ = staticmethod(impl)
    return impl


def _jit(fn):
    """``njit(cache=True, nogil=True, _nrt=False, no_cfunc_wrapper=True)(fn)`` with the cache in
    the kernel folder (or ``fn``)."""
    njit = _numba_njit()
    if njit is None:
        return fn
    from numba.core import config

    from rptcal.kernel_cache import kernel_cache_dir

    cache_dir = kernel_cache_dir()
    with _CONFIG_LOCK:                   # numba's config is global: one dispatcher at a time
        saved = config.CACHE_DIR
        if cache_dir is not None:
            config.CACHE_DIR = cache_dir     # read once, when the dispatcher is made
        try:
            # no writable cache folder: compile in memory (numba would refuse cache=True).
            # _nrt=False: kernels allocate nothing (they index flat buffers), so numba's
            # reference counting of the buffers passed from kernel to kernel — two atomic
            # operations per buffer and call, a fifth of the closed loop's time — is left out;
            # a kernel that allocated would fail to compile, not run unsafely.
            # no_cfunc_wrapper: the C-callable wrapper numba builds beside every function serves
            # only a kernel passed around as a first-class function value, which none is (they
            # call each other directly); leaving it out saves some 9 % of a cold compile
            dispatcher = njit(cache=cache_dir is not None, nogil=True, _nrt=False,
                              no_cfunc_wrapper=True)(fn)
        finally:
            config.CACHE_DIR = saved
    dispatcher.compile = _unwrapped(dispatcher.compile)
    return dispatcher


# --- buffer indexing without the negative-index wraparound ---------------------------------------
# numba compiles ``P[i]`` for a signed integer ``i`` as Python does, ``P[i + n if i < 0 else i]``:
# a compare and a conditional move on every access, some 15 % of the closed loop (thousands of
# buffer reads per step), and it keeps LLVM from folding the offset arithmetic. Kernels never
# index with a negative value: offsets into a buffer are ≥ 0 by construction, a block offset of −1
# ("none") is tested before any lookup uses it, and the exported C step (rptcal.codegen), which
# gives the same bits on every shipped scenario (tests/test_codegen_c.py), has no wraparound
# either. So kernels are compiled with integer indices lowered as numba lowers unsigned ones:
# numba's helper for it is replaced while, and only while, a kernel compiles — under numba's own
# compiler lock, so no other code in the process is compiled in that window. Where the helper is
# not as expected (another numba), kernels compile with the wraparound, as before.

_UNWRAPPED = {"depth": 0, "original": None}
_NO_LOCK = threading.RLock()


def _lowering_module():
    """numba's array-indexing module, if its integer-index helper is the one replaced here."""
    import inspect

    try:
        from numba.np import arrayobj
        params = list(inspect.signature(arrayobj.fix_integer_index).parameters)
    except (ImportError, AttributeError, TypeError, ValueError):
        return None
    return arrayobj if params == ["context", "builder", "idxty", "idx", "size"] else None


def _index_as_is(context, builder, idxty, idx, size):
    """numba's ``fix_integer_index`` for a kernel: the index cast to ``intp``, not wrapped."""
    from numba.core import types

    return context.cast(builder, idx, idxty, types.intp)


class unwrapped_indexing:
    """Context manager: numba compiles integer indices without negative wraparound inside it
    (reentrant; holds numba's global compiler lock, see the notes above)."""

    def __enter__(self):
        try:
            from numba.core.compiler_lock import global_compiler_lock
        except ImportError:          # another numba: no lock to hold, so nothing is replaced
            global_compiler_lock = None
        self._lock = global_compiler_lock if global_compiler_lock is not None else _NO_LOCK
        self._lock.acquire()
        if _UNWRAPPED["depth"] == 0:
            module = _lowering_module() if global_compiler_lock is not None else None
            _UNWRAPPED["module"] = module
            if module is not None:
                _UNWRAPPED["original"] = module.fix_integer_index
                module.fix_integer_index = _index_as_is
        _UNWRAPPED["depth"] += 1
        return self

    def __exit__(self, *exc) -> None:
        _UNWRAPPED["depth"] -= 1
        if _UNWRAPPED["depth"] == 0 and _UNWRAPPED.get("module") is not None:
            _UNWRAPPED["module"].fix_integer_index = _UNWRAPPED["original"]
        self._lock.release()


def _unwrapped(compile_method):
    """A dispatcher's ``compile`` that compiles (or loads from the cache) inside
    :class:`unwrapped_indexing`: numba calls it for every new signature, the kernel's own first
    call and the callers' typing alike.

    The argument types are compiled without their literal values. A kernel called by another
    with a constant (the drive index ``0`` or ``1``, a tuple holding ``False``) is otherwise
    typed by the constant, ``Literal[int](0)``, and numba compiles one specialisation per
    constant: the hydraulic model's chain twice over, the drive functions once per drive. The
    caller's typing then picks the plain signature (a literal converts to its type), and LLVM
    still folds the constant where it inlines the call, so the machine code runs as fast and
    gives the same bits (every shipped scenario's run table), while a cold compile of
    ``rptcal emulate``'s kernels takes a quarter less CPU (59 → 45 s in one process).
    """
    def compile(sig):
        if isinstance(sig, tuple):
            from numba.core.types import unliteral

            sig = tuple(unliteral(a) for a in sig)
        with unwrapped_indexing():
            return compile_method(sig)

    return compile


def _find_kernel(module: str, qualname: str):
    from importlib import import_module

    obj = import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def _aot_name(fn) -> str | None:
    """``runtime_simulate__closed_loop`` for a module-level kernel of rptcal, else None."""
    module = getattr(fn, "__module__", "") or ""
    if not module.startswith("rptcal.") or "." in fn.__qualname__:
        return None
    return module[len("rptcal."):].replace(".", "_") + "__" + fn.__qualname__


def _make_kernel(fn, reduce: tuple, aot_name: str | None) -> Kernel:
    cls = type(fn.__name__, (Kernel,), {
        "__slots__": (), "__module__": fn.__module__, "__doc__": fn.__doc__,
        "__wrapped__": staticmethod(fn), "py_func": staticmethod(fn), "aot_name": aot_name,
        "_reduce": reduce})
    return cls()


def kernel(fn):
    """Decorate a per-step kernel: compiled with numba when available, else ``fn`` itself.

    A kernel works on Python floats, ints and flat float buffers (indexing only, no numpy calls),
    so the same source runs compiled or interpreted. Buffers must come from :func:`kernel_buffer`.
    Two rules follow from how kernels are compiled: a kernel allocates nothing (no reference
    counting, so an allocation fails to compile), and it never indexes with a negative number
    (compiled, ``P[-1]`` is the element before ``P[0]``, not the last; see
    :class:`unwrapped_indexing`).
    The kernel is compiled on its first call (or loaded: compiled kernels are cached on disk, see
    :mod:`rptcal.kernel_cache`, so only the first run after a change pays the compilation, and
    ``rptcal warmup`` pays it ahead), and a module-level kernel of rptcal that the ahead-of-time
    module exports runs from there without numba being imported at all.

    Parameters
    ----------
    fn : callable
        The kernel function.

    Returns
    -------
    Kernel or callable
        The :class:`Kernel` (called like ``fn``) or ``fn`` when kernels run interpreted.
    """
    if not jit_enabled():
        return fn
    return _make_kernel(fn, (_find_kernel, (fn.__module__, fn.__qualname__)), _aot_name(fn))


def kernel_cache_cold(name: str) -> bool:
    """Whether the kernel ``name`` will be compiled on its first call (no cached machine code).

    See :func:`rptcal.kernel_cache.kernel_cache_cold`.

    Parameters
    ----------
    name : str
        The kernel's function name, e.g. ``"closed_loop"``.

    Returns
    -------
    bool
    """
    from rptcal.kernel_cache import kernel_cache_cold as cold

    return cold(name)


def kernel_backend() -> str:
    """``"numba"`` if kernels are compiled, ``"python"`` if they run interpreted."""
    return "numba" if jit_enabled() else "python"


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
    return arr if jit_enabled() else arr.tolist()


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

        if not jit_enabled():
            _JIT_STATE[key] = step
        else:
            _JIT_STATE[key] = _make_kernel(step, (rk4_kernel, (f,)), None)
    return _JIT_STATE[key]
