"""Packages whose names are imported when first asked for (PEP 562).

A package such as :mod:`rptcal.tables` offers the names of its modules at the top
(``from rptcal.tables import TableSet``); importing all those modules whenever one of them is
needed (the runtime needs one dataclass of :mod:`rptcal.dtc.lookup`, not the DTC fitting) costs
every ``rptcal emulate`` some 30 ms. :func:`lazy_exports` gives such a package a module
``__getattr__`` that imports the defining module on first access, and a ``__dir__`` that lists
the names; ``from package import name`` and ``package.submodule`` work as before.

:func:`import_ahead` imports modules a command will need later in a background thread, while
the command's main thread runs code that releases the GIL (the closed loop's kernels).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Mapping
from importlib import import_module

__all__ = ["lazy_exports", "import_ahead"]


def lazy_exports(package: str, exports: Mapping[str, str],
                 names: Callable[[], object]) -> tuple[Callable, Callable]:
    """The ``__getattr__`` and ``__dir__`` of a package that imports its names when asked.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping
        Each public name → the module that defines it (absolute, or relative to ``package``
        when it starts with ``.``).
    names : callable
        The package's ``globals`` (for ``__dir__``).

    Returns
    -------
    (callable, callable)
        ``__getattr__(name)``: the name from its module (looked up there on every access, so
        that a patched module is seen), or a submodule not imported yet; AttributeError
        otherwise. ``__dir__()``.
    """
    def __getattr__(name: str):
        module = exports.get(name)
        if module is not None:
            return getattr(import_module(module, package if module.startswith(".") else None), name)
        if name.startswith("_"):
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        try:     # a submodule not imported yet (rptcal.io.tables after ``import rptcal.io``)
            return import_module(f"{package}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{package}.{name}":
                raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None

    def __dir__() -> list[str]:
        return sorted({*names(), *exports})

    return __getattr__, __dir__


def import_ahead(modules: Iterable[str]) -> threading.Thread | None:
    """Import ``modules`` in a background (daemon) thread, in order, and return the thread.

    For a command whose main thread is about to run code that releases the GIL (``rptcal
    emulate``'s closed loop: numba kernels, just-in-time or ahead-of-time, release it): the
    imports then cost no wall time. Python's import locks make a later ``import`` of one of the
    modules in the main thread wait for this one to finish, so the module is never half
    imported. A module that fails to import is skipped here: the main thread's own import
    raises the error where the command handles it.

    Parameters
    ----------
    modules : iterable of str
        Absolute module names (already imported ones cost nothing).

    Returns
    -------
    threading.Thread or None
        The started thread, or None when there is nothing to import.
    """
    import sys

    todo = [m for m in modules if m not in sys.modules]
    if not todo:
        return None

    def run() -> None:
        for name in todo:
            try:
                import_module(name)
            except Exception:            # noqa: BLE001 (raised again by the main thread's import)
                continue

    thread = threading.Thread(target=run, name="rptcal-import-ahead", daemon=True)
    thread.start()
    return thread
