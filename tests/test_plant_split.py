"""The closed-loop models in three modules: kernels (plant), slots and packers (plant_layout),
parameter objects (plant_params).

* every slot a kernel reads as a compile-time constant lives in a file the kernel cache hashes
  (else a changed slot would leave stale machine code in the cache);
* the slots of each block do not overlap and fit the block;
* ``rptcal.runtime.plant`` still exports what it did before the split, as the very objects of
  their new homes.
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

import rptcal
from rptcal import kernel_cache
from rptcal.integrator import Kernel

ROOT = Path(rptcal.__file__).resolve().parent

#: Modules whose kernels read the closed-loop slots (and the other runtime kernels, for good measure).
KERNEL_MODULES = ("rptcal.runtime.plant", "rptcal.runtime.simulate", "rptcal.runtime.batch",
                  "rptcal.runtime.step", "rptcal.runtime.rpt", "rptcal.runtime.conduit",
                  "rptcal.runtime.observer", "rptcal.runtime.safety", "rptcal.runtime.rpt4q")


def _hashed(path: Path) -> bool:
    """Whether :func:`rptcal.kernel_cache.kernel_cache_dir` includes the file in its hash (its own
    test, :func:`rptcal.kernel_cache.hashed_source`)."""
    return kernel_cache.hashed_source(path.name, path.read_bytes())


def _file(module: str) -> Path:
    spec = importlib.util.find_spec(module)
    return Path(spec.origin).resolve()


@functools.cache
def _body(path: Path) -> list[ast.stmt]:
    """The module-level statements of a source file (parsed once: some 150 lookups use them)."""
    return ast.parse(path.read_text(encoding="utf-8")).body


def _home(module: str, name: str, depth: int = 0) -> Path | None:
    """The file that assigns the module-level ``name`` that ``module`` has, following its
    ``from … import`` statements (None: not assigned in the package)."""
    if depth > 10 or not module.startswith("rptcal"):
        return None
    path = _file(module)
    for node in _body(path):
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                return path
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                if (alias.asname or alias.name) == name:
                    return _home(node.module, alias.name, depth + 1)
    return None


def _kernels(module):
    """The kernels defined in ``module`` (their Python functions)."""
    for k in vars(module).values():
        fn = getattr(k, "py_func", None)
        if isinstance(k, Kernel) and fn is not None and fn.__module__ == module.__name__:
            yield fn


def test_every_slot_a_kernel_reads_is_in_a_hashed_file():
    checked = 0
    stale = []
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for fn in _kernels(module):
            for g in fn.__code__.co_names:
                value = fn.__globals__.get(g)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    continue
                path = _home(name, g)
                assert path is not None, f"{name}.{fn.__name__}: where is {g} assigned?"
                checked += 1
                if not _hashed(path):
                    stale.append(f"{name}.{fn.__name__} reads {g} of {path.relative_to(ROOT)}")
    assert checked > 100          # the plant and closed-loop kernels read some 150 slots
    assert not stale, "\n".join(stale)


def test_plant_layout_is_a_kernel_source():
    from rptcal.runtime import plant_layout

    assert _hashed(Path(plant_layout.__file__))
    # though it defines no kernels
    assert not list(_kernels(plant_layout))


#: Widths of the slots that hold more than one number (the rest hold one), from the kernels.
WIDE = {"PL_COG1": 3, "PL_COG2": 3, "PL_DECAY": 9, "PS_X": 4, "PS_SCR": 20, "PS_CELL": 20,
        "RS_X": 5, "RS_SCR": 25}


@pytest.mark.parametrize("prefix, size", [("PL_", "PLANT_SIZE"), ("RF_", "REF_SIZE"),
                                          ("PS_", "PS_SIZE"), ("RS_", "RS_SIZE")])
def test_slots_do_not_overlap(prefix, size):
    from rptcal.runtime import plant_layout as L

    text = Path(L.__file__).read_text(encoding="utf-8")
    names = re.findall(rf"^({prefix}[A-Z0-9]+) = ", text, re.M)
    slots = [n for n in names if n not in (f"{prefix}BASE", f"{prefix}SIZE")]
    assert len(slots) >= 6
    used: dict[int, str] = {}
    for n in slots:
        start = getattr(L, n)
        for i in range(start, start + WIDE.get(n, 1)):
            assert i not in used, f"{n} overlaps {used[i]} at {i}"
            used[i] = n
    assert max(used) < getattr(L, size)
    # the blocks follow each other
    assert L.REF_BASE == L.PLANT_BASE + L.PLANT_SIZE and L.SIM_SIZE == L.REF_BASE + L.REF_SIZE
    assert L.RS_BASE == L.PS_BASE + L.PS_SIZE and L.STATE_SIZE == L.RS_BASE + L.RS_SIZE


#: ``rptcal.runtime.plant.__all__`` before the split.
OLD_ALL = ["SpeedController", "EmulatorRig", "HydraulicSetup", "PLANT_BASE", "REF_BASE", "SIM_SIZE",
           "PS_BASE", "RS_BASE", "STATE_SIZE", "pack_plant", "pack_reference", "pi_control",
           "encoder_speed", "plant_measure", "plant_control", "plant_advance", "reference_measure",
           "reference_control", "reference_advance", "plant_angles", "Cogging"]


def test_plant_reexports_what_moved():
    from rptcal.runtime import plant, plant_layout, plant_params

    assert plant.__all__ == OLD_ALL
    moved = [n for n in re.findall(r"^([A-Z][A-Z0-9_]*) = ",
                                   Path(plant_layout.__file__).read_text(encoding="utf-8"), re.M)]
    moved += plant_layout.__all__ + plant_params.__all__
    assert len(set(moved)) == 87 + 2 + 4         # the slots, the packers, the parameter objects
    for n in moved:
        home = plant_params if n in plant_params.__all__ else plant_layout
        assert getattr(plant, n) is getattr(home, n), n
    for n in OLD_ALL:
        assert getattr(plant, n) is not None
