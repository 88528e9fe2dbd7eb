"""The bundle layout (SPEC §5, schema 1): the one place that knows where everything lives.

* :mod:`~rptcal.bundle.layout.paths`: the group-path map (one function per kind of group) and the
  stage → groups table :data:`STAGE_GROUPS`;
* :mod:`~rptcal.bundle.layout.stages`: typed readers (``read_tables`` → ``TableSet``, with the
  four-quadrant tables of schema 1.1 when present,
  ``read_friction``, ``read_inertia``, ``read_dtc``) and the writers the stage commands use;
* :mod:`~rptcal.bundle.layout.rig`: the ``/rig`` groups (``write_rig``, ``read_rig``);
* :mod:`~rptcal.bundle.layout.files`: the schema names and reading a fragment-or-bundle file.

Fragments hold their stage's groups exactly as the bundle does, so every reader takes either.
"""

from rptcal.bundle.layout.files import BUNDLE_SCHEMA, FRAGMENT_SCHEMA, read_stage_file
from rptcal.bundle.layout.paths import (
    EXPECTED_GROUPS,
    FOUR_QUADRANT_GROUPS,
    PROVENANCE,
    RIG,
    RIG_SECTIONS,
    ROOT,
    STAGE_GROUPS,
    STAGES,
    TOP_GROUPS,
    dtc_group,
    four_quadrant_group,
    four_quadrant_pattern,
    friction_group,
    friction_pattern,
    friction_prefix,
    inertia_group,
    is_stage_group,
    rig_group,
    rig_subgroup,
    runner_name,
    runner_number,
    split_group,
    stage_of,
    stage_prefix,
    stage_root,
    tables_group,
    tables_mode_group,
    tables_pattern,
)
from rptcal.bundle.layout.rig import read_rig, write_rig
from rptcal.bundle.layout.stages import (
    FOUR_QUADRANT_UNITS,
    FRICTION_TABLES,
    DTCGroup,
    FrictionGroup,
    InertiaGroup,
    StageGroup,
    dtc_node,
    friction_setups,
    has_four_quadrant,
    has_tables,
    read_dtc,
    read_four_quadrant,
    read_friction,
    read_inertia,
    read_tables,
    write_dtc,
    write_four_quadrant,
    write_friction,
    write_inertia,
    write_tables,
)

__all__ = [
    "BUNDLE_SCHEMA", "FRAGMENT_SCHEMA", "read_stage_file",
    "EXPECTED_GROUPS", "FOUR_QUADRANT_GROUPS", "PROVENANCE", "RIG", "RIG_SECTIONS", "ROOT",
    "STAGE_GROUPS", "STAGES", "TOP_GROUPS", "dtc_group", "four_quadrant_group",
    "four_quadrant_pattern", "friction_group", "friction_pattern", "friction_prefix",
    "inertia_group", "is_stage_group", "rig_group", "rig_subgroup", "runner_name",
    "runner_number", "split_group", "stage_of", "stage_prefix", "stage_root", "tables_group",
    "tables_mode_group", "tables_pattern",
    "read_rig", "write_rig",
    "FRICTION_TABLES", "FOUR_QUADRANT_UNITS", "DTCGroup", "FrictionGroup", "InertiaGroup",
    "StageGroup", "dtc_node",
    "friction_setups", "has_four_quadrant", "has_tables", "read_dtc", "read_four_quadrant",
    "read_friction", "read_inertia", "read_tables", "write_dtc", "write_four_quadrant",
    "write_friction", "write_inertia", "write_tables",
]
