"""Packages whose names are imported when first asked for (PEP 562).

A package such as :mod:`rptcal.tables` offers the names of its modules at the top
(``from rptcal.tables import TableSet``); importing all those modules whenever one of them is
needed (the runtime needs one dataclass of :mod:`rptcal.dtc.lookup`, not the DTC fitting) costs
every ``rptcal emulate`` some 30 ms. :func:`lazy_exports` gives such a package a module
``__getattr__`` that imports the defining module on first access, and a ``__dir__`` that lists
the names; ``from package import name`` and ``package.submodule`` work as before.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module

__all__ = ["lazy_exports"]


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
