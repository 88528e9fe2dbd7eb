"""Kernels index their buffers without numba's negative-index wraparound (rptcal.integrator).

The lowering is replaced only while a kernel compiles: a kernel reads ``a[-1]`` as the element
before ``a[0]`` (here inside a larger array, so the read is defined), code compiled outside it
as Python does, and numba's helper is back afterwards. The kernels' sources have no negative
index, and the runs they give are checked against the wraparound build elsewhere (the C export
of tests/test_codegen_c.py has none either).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import textwrap

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from rptcal import integrator  # noqa: E402
from rptcal.integrator import Kernel, kernel_backend  # noqa: E402

pytestmark = pytest.mark.skipif(kernel_backend() != "numba", reason="kernels run interpreted")


def _last(a, i):
    return a[i]


def test_a_kernel_reads_a_negative_index_unwrapped_and_other_code_as_python():
    from numba.np import arrayobj

    original = arrayobj.fix_integer_index
    base = np.arange(10.0)
    view = base[5:]               # view[-1] wraps to 9.0; unwrapped it is base[4] = 4.0
    compiled = numba.njit(_last)
    compiled.compile = integrator._unwrapped(compiled.compile)
    assert compiled(view, -1) == 4.0
    assert compiled(view, 2) == 7.0
    assert arrayobj.fix_integer_index is original
    assert numba.njit(_last)(view, -1) == 9.0          # compiled outside: Python's meaning


def test_an_unexpected_numba_helper_keeps_the_wraparound(monkeypatch):
    from numba.np import arrayobj

    def other(context, builder, idxty, idx, size, extra=None):
        return arrayobj.__dict__["_saved"](context, builder, idxty, idx, size)

    monkeypatch.setitem(arrayobj.__dict__, "_saved", arrayobj.fix_integer_index)
    monkeypatch.setattr(arrayobj, "fix_integer_index", other)
    assert integrator._lowering_module() is None
    compiled = numba.njit(_last)
    compiled.compile = integrator._unwrapped(compiled.compile)
    assert compiled(np.arange(10.0)[5:], -1) == 9.0
    assert arrayobj.fix_integer_index is other


def _kernel_functions():
    import rptcal

    for info in pkgutil.walk_packages(rptcal.__path__, "rptcal."):
        if info.name.endswith("__main__"):
            continue
        try:
            module = importlib.import_module(info.name)
        except Exception:          # noqa: BLE001 (optional dependencies of other modules)
            continue
        for obj in vars(module).values():
            if isinstance(obj, Kernel) and obj.py_func.__module__ == info.name:
                yield obj.py_func


def test_no_kernel_source_indexes_with_a_negative_number():
    """A literal negative index (``a[-1]``, ``a[-k]``) in a kernel would now read before the
    buffer: none has one."""
    seen, found = 0, []
    for fn in _kernel_functions():
        seen += 1
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
        for node in ast.walk(tree):
            if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.UnaryOp) \
                    and isinstance(node.slice.op, ast.USub):
                found.append(f"{fn.__module__}.{fn.__qualname__}: {ast.unparse(node)}")
    assert seen > 60            # the runtime's, the plant's and the synthetic rig's kernels
    assert not found, found


def test_without_numbas_compiler_lock_nothing_is_replaced(monkeypatch):
    """Another numba without ``numba.core.compiler_lock``: the helper is not replaced (not
    outside numba's lock), so kernels would compile with the wraparound."""
    import sys

    from numba.np import arrayobj

    original = arrayobj.fix_integer_index
    with integrator.unwrapped_indexing():            # with the lock: replaced
        assert arrayobj.fix_integer_index is integrator._index_as_is
    monkeypatch.setitem(sys.modules, "numba.core.compiler_lock", None)   # its import fails
    with integrator.unwrapped_indexing():
        assert arrayobj.fix_integer_index is original
    assert arrayobj.fix_integer_index is original


def _scaled(a, i, flags):
    return a[i] * (2.0 if flags[0] else 3.0) + flags[1]


def test_a_kernel_called_with_constants_is_compiled_once_without_the_literals():
    """A callee called with a constant index and a tuple holding ``False`` from two places:
    one plain signature (int64, a tuple of bool and float), not one per constant, and the
    caller's results as with the literal specialisations."""
    callee = numba.njit(_scaled)
    callee.compile = integrator._unwrapped(callee.compile)

    def _two_calls(a, x):
        return callee(a, 0, (False, x)) + callee(a, 1, (True, x))

    caller = numba.njit(_two_calls)
    caller.compile = integrator._unwrapped(caller.compile)
    a = np.array([1.5, 4.0])
    assert caller(a, 0.25) == 1.5 * 3.0 + 0.25 + 4.0 * 2.0 + 0.25
    (sig,) = callee.signatures                 # the two calls share one specialisation
    assert not any(isinstance(t, numba.types.Literal) for t in sig)
    assert sig[1] == numba.types.int64
    assert sig[2] == numba.types.Tuple((numba.types.boolean, numba.types.float64))
    plain = numba.njit(_scaled)              # without the wrapper: one per constant
    literal = numba.njit(lambda a, x: plain(a, 0, (False, x)) + plain(a, 1, (True, x)))
    assert literal(a, 0.25) == caller(a, 0.25)
    assert len(plain.signatures) == 2
