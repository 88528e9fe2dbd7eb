"""The group paths of a bundle and of a stage fragment (SPEC §5, schema 1): the one map.

Every other module names a group through these functions; no other module spells a path::

    /                                   root attributes
    /rig/{machine,conduit,limits}       rig_group(section); /rig/conduit/minor_losses:
                                        rig_subgroup("conduit", "minor_losses")
    /tables/{pump,turbine}/runner{1,2}  tables_group(mode, runner)
    /tables/{pump,turbine}/runner{1,2}/four_quadrant   four_quadrant_group(mode, runner)
                                        (schema 1.1)
    /friction/{hydraulic,emulator}/runner{1,2}   friction_group(setup, runner)
    /inertia/{hydraulic,emulator}/runner{1,2}    inertia_group(setup, runner)
    /dtc/runner{1,2}                    dtc_group(runner)
    /provenance                         PROVENANCE

A ``runner`` is given as its number (``1``, ``2``) or its name (``"runner1"``).
"""

from __future__ import annotations

from rptcal.conventions import MODES, RUNNERS, SETUPS
from rptcal.io.hdf5tree import norm_path

__all__ = [
    "ROOT",
    "PROVENANCE",
    "RIG",
    "RIG_SECTIONS",
    "STAGES",
    "STAGE_GROUPS",
    "EXPECTED_GROUPS",
    "TOP_GROUPS",
    "runner_name",
    "runner_number",
    "stage_root",
    "stage_prefix",
    "rig_group",
    "rig_subgroup",
    "tables_group",
    "tables_mode_group",
    "tables_pattern",
    "four_quadrant_group",
    "four_quadrant_pattern",
    "FOUR_QUADRANT_GROUPS",
    "friction_group",
    "friction_prefix",
    "friction_pattern",
    "inertia_group",
    "dtc_group",
    "split_group",
    "stage_of",
    "is_stage_group",
]

#: The root group.
ROOT = "/"
#: The provenance group: one row per input.
PROVENANCE = "/provenance"
#: The rig group.
RIG = "/rig"
#: The rig sections, one group each.
RIG_SECTIONS = ("machine", "conduit", "limits")
#: The stages, one top-level group each (and one fragment kind each).
STAGES = ("tables", "friction", "inertia", "dtc")


def runner_name(runner: int | str) -> str:
    """``"runner1"`` for ``1`` or ``"runner1"``."""
    return runner if isinstance(runner, str) else f"runner{int(runner)}"


def runner_number(runner: int | str) -> int:
    """``1`` for ``1`` or ``"runner1"``; ValueError for anything else."""
    return int(runner.rsplit("runner", 1)[1]) if isinstance(runner, str) else int(runner)


def stage_root(stage: str) -> str:
    """The top-level group of a stage, e.g. ``/tables``."""
    return f"/{stage}"


def stage_prefix(stage: str) -> str:
    """The prefix of every group of a stage, e.g. ``/tables/``."""
    return f"/{stage}/"


def rig_group(section: str) -> str:
    """The group of a rig section (``machine``, ``conduit``, ``limits``)."""
    return f"{RIG}/{section}"


def rig_subgroup(section: str, key: str) -> str:
    """The group of a table inside a rig section (``/rig/conduit/minor_losses``)."""
    return f"{RIG}/{section}/{key}"


def tables_group(mode: str, runner: int | str) -> str:
    """The C_h, η tables of a mode and runner (SPEC §4.1)."""
    return f"/tables/{mode}/{runner_name(runner)}"


def tables_mode_group(mode: str) -> str:
    """The group of the tables of one mode (both runners), e.g. ``/tables/pump``."""
    return f"/tables/{mode}"


def tables_pattern() -> str:
    """The table groups as a pattern, for messages."""
    return "/tables/{pump,turbine}/runner{1,2}"


def four_quadrant_group(mode: str, runner: int | str) -> str:
    """The four-quadrant tables WH, WB of a mode and runner (issue #16; schema 1.1)."""
    return f"{tables_group(mode, runner)}/four_quadrant"


def four_quadrant_pattern() -> str:
    """The four-quadrant groups as a pattern, for messages."""
    return "/tables/{pump,turbine}/runner{1,2}/four_quadrant"


def friction_group(setup: str, runner: int | str) -> str:
    """The friction of a setup and runner (SPEC §4.2)."""
    return f"/friction/{setup}/{runner_name(runner)}"


def friction_prefix(setup: str) -> str:
    """The prefix of the runner groups of a setup's friction (``/friction/emulator/runner``)."""
    return f"/friction/{setup}/runner"


def friction_pattern(setup: str) -> str:
    """The friction groups of a setup as a pattern, for messages."""
    return f"/friction/{setup}/runnerN"


def inertia_group(setup: str, runner: int | str) -> str:
    """The inertia of a setup and runner (SPEC §4.2, eq. 11)."""
    return f"/inertia/{setup}/{runner_name(runner)}"


def dtc_group(runner: int | str) -> str:
    """The DTC calibration of a runner (SPEC §4.3)."""
    return f"/dtc/{runner_name(runner)}"


#: The groups each stage contributes to a complete bundle.
STAGE_GROUPS: dict[str, tuple[str, ...]] = {
    "tables": tuple(tables_group(m, r) for m in MODES for r in RUNNERS),
    "friction": tuple(friction_group(s, r) for s in SETUPS for r in RUNNERS),
    "inertia": tuple(inertia_group(s, r) for s in SETUPS for r in RUNNERS),
    "dtc": tuple(dtc_group(r) for r in RUNNERS),
}
#: The four-quadrant groups a bundle may hold (optional, schema 1.1).
FOUR_QUADRANT_GROUPS: tuple[str, ...] = tuple(four_quadrant_group(m, r) for m in MODES
                                              for r in RUNNERS)
#: Every stage group of a complete bundle.
EXPECTED_GROUPS: tuple[str, ...] = tuple(g for gs in STAGE_GROUPS.values() for g in gs)
#: The top-level groups of schema 1.
TOP_GROUPS = ("rig", *STAGES, "provenance")


def split_group(path: str) -> list[str]:
    """The components of a group path (``/tables/pump/runner1`` → ``["tables", "pump",
    "runner1"]``)."""
    return [p for p in norm_path(path).split("/") if p]


def stage_of(path: str) -> str | None:
    """The stage a group belongs to (its first component if a stage), else None."""
    parts = split_group(path)
    return parts[0] if parts and parts[0] in STAGES else None


def is_stage_group(path: str) -> bool:
    """True for a group under one of the stage groups (``/tables/…``, ``/friction/…``…)."""
    return norm_path(path).startswith(tuple(stage_prefix(s) for s in STAGES))
