"""The pipeline project file (TOML): which rig, CFD sets, rig logs and scenarios make a bundle.

Example (``datasets/project.toml``)::

    [project]
    name = "synthetic-cr-rpt"
    rig = "rig.toml"                # paths are relative to the project file
    bundles = "../bundles"
    reports = "../reports"
    work = "../build/pipeline"
    truth = "truth.json"            # optional; synthetic data only

    [tables]
    cfd = ["cfd_runs.parquet"]
    zeta_tol = 0.005                # optional
    channels = "cfd_map.toml"       # optional channel map

    [friction.hydraulic]
    logs = ["friction_hydraulic.parquet"]
    [friction.emulator]
    im = ["friction_emulator_im.parquet"]
    pmsm = ["friction_emulator_pmsm.parquet"]

    [inertia.hydraulic]
    logs = ["coastdown_hydraulic_1.parquet"]
    [inertia.emulator]
    logs = ["coastdown_emulator_1.parquet"]
    omega_end = 35.0

    [dtc]
    logs = ["dtc_map.parquet"]
    reference = "airgap"

    [emulate]
    scenarios = ["scenarios/pump.toml"]
    plant = "plant.toml"          # optional: an independent emulator rig (rptcal emulate --plant)

Every section but ``[project]`` is optional; a stage without inputs is skipped. Each stage table may
name a ``channels`` map used for all its logs.

Besides its inputs, a stage section may set every option of its command, with the command
line's spelling (``zeta_tol``, ``zeta_step``, ``strict``; ``robust = "soft_l1"``, ``f_scale``,
``settle``, ``min_duration``, ``omega_min``, ``offset``, ``accept_poor_fit``, ``rate``;
``omega_end``, ``t0``; ``settle``…): the keys are the fields of the stage's options dataclass
(:mod:`rptcal.options.stages`, :data:`SECTIONS`), checked as the command line checks them, so a
bad value fails before any stage runs. ``robust = true`` (older project files) means
``"soft_l1"``, ``false`` ordinary least squares. The setup of a ``[friction.*]`` or
``[inertia.*]`` section, and the machine of each emulator friction log (its ``im`` or ``pmsm``
key), are implied by the section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rptcal.errors import ConfigError, InputError
from rptcal.io.config import (
    boolean,
    choice,
    did_you_mean,
    is_bool,
    read_toml,
    real,
    reject_unknown,
    show,
    string,
)
from rptcal.options import stages as o
from rptcal.options.spec import specs


@dataclass(frozen=True)
class Section:
    """A stage section of the project file.

    Parameters
    ----------
    options : type
        The options dataclass of the stage (:mod:`rptcal.options.stages`).
    inputs : tuple of str
        Its keys naming input files (lists of paths); a section naming none is skipped.
    fixed : dict
        Options the section implies (``setup``).
    exclude : tuple of str
        Options of the dataclass this section cannot set.
    """

    options: type
    inputs: tuple[str, ...]
    fixed: dict[str, Any] = field(default_factory=dict)
    exclude: tuple[str, ...] = ()

    def keys(self) -> list[str]:
        """Every key of the section: the inputs, then the options with the CLI's spelling."""
        return [*self.inputs, *(name for name, (_, s) in specs(self.options).items()
                                if s.project and name not in self.exclude)]


#: The stage sections: their options dataclass, input keys and implied options.
SECTIONS: dict[str, Section] = {
    "tables": Section(o.BuildTables, ("cfd",)),
    "friction.hydraulic": Section(o.FitFriction, ("logs",), {"setup": "hydraulic"}),
    "friction.emulator": Section(o.FitFriction, ("im", "pmsm"), {"setup": "emulator"},
                                 exclude=("offset_from",)),
    "inertia.hydraulic": Section(o.IdentifyInertia, ("logs", "torque_steps"),
                                 {"setup": "hydraulic"}),
    "inertia.emulator": Section(o.IdentifyInertia, ("logs", "torque_steps"),
                                {"setup": "emulator"}),
    "dtc": Section(o.CalibrateDtc, ("logs",)),
    "emulate": Section(o.Emulate, ("scenarios",)),
}
_PROJECT_KEYS = ("name", "rig", "bundles", "reports", "work", "truth")
_TABLES = ("project", *SECTIONS)
_PATH_KEYS = {"rig", "bundles", "reports", "work", "truth"}
#: Keys whose value is a list of input files.
_PATH_LISTS = {k for sec in SECTIONS.values() for k in sec.inputs} | {
    name for sec in SECTIONS.values() for name, (_, s) in specs(sec.options).items()
    if s.kind == "paths"}


@dataclass
class Project:
    """A parsed project file; every path is absolute."""

    path: Path
    name: str
    rig: Path | None
    bundles: Path
    reports: Path
    work: Path
    truth: Path | None
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: Stage sections present in the file but naming no input: ``{section: reason}``.
    skipped: dict[str, str] = field(default_factory=dict)
    #: The checked options of each stage section (:mod:`rptcal.options.stages`).
    options: dict[str, Any] = field(default_factory=dict)

    def stage(self, key: str) -> dict[str, Any] | None:
        """The keys given in a stage section (``tables``, ``friction.hydraulic``…) or None.

        None also for a section that names none of its inputs (see :attr:`skipped`).
        """
        return self.stages.get(key)

    def inputs(self) -> list[Path]:
        """Every input file the project names (the project file, rig, truth, data, maps)."""
        out = [self.path, *([self.rig] if self.rig else []), *([self.truth] if self.truth else [])]
        for opts in self.stages.values():
            for key, value in opts.items():
                if key in _PATH_LISTS:
                    out.extend(value)
                elif key == "channels":
                    out.append(value)
        return out


def _suggest(key: str, known: list[str]) -> str:
    return did_you_mean(key, known) or f" (known: {', '.join(known)})"


def _flatten(doc: dict[str, Any], src: str) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for top, value in doc.items():
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: '{top}' must be a table{_suggest(top, list(_TABLES))}")
        if top in _TABLES:
            out[top] = value
            continue
        subs = {k: v for k, v in value.items() if isinstance(v, dict)}
        known_subs = [s.split(".", 1)[1] for s in _TABLES if s.startswith(top + ".")]
        if not known_subs:
            tops = sorted({s.split(".")[0] for s in _TABLES})
            raise ConfigError(f"{src}: unknown table '[{top}]'{_suggest(top, tops)}")
        extra = [k for k in value if k not in subs]
        if extra:
            raise ConfigError(f"{src}: unknown key '{top}.{extra[0]}'"
                              f"{_suggest(extra[0], known_subs)}")
        for sub, body in subs.items():
            full = f"{top}.{sub}"
            if full not in _TABLES:
                raise ConfigError(f"{src}: unknown table '[{full}]'{_suggest(sub, known_subs)}")
            out[full] = body
    return out


_LOSSES = tuple(x for x in o.ROBUST_LOSSES if x != "linear") + ("linear",)


def _paths(src: str, where: str, value: Any, base: Path) -> list[Path]:
    if not isinstance(value, list):
        raise ConfigError(f"{src}: '{where}' must be a list, got {show(value)}")
    if not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{src}: '{where}' must be a non-empty list of paths")
    out = [(base / v).resolve() for v in value]
    for p in out:
        if not p.exists():
            raise ConfigError(f"{src}: '{where}': {p}: file not found")
    return out


def _option(src: str, where: str, kind: str, value: Any, choices: tuple[str, ...]) -> Any:
    """A stage option's value as its command line gives it (``kind``: :class:`~rptcal.options.spec.Spec`)."""
    if kind == "real":
        return real(src, where, value)
    if kind == "bool":
        return boolean(src, where, value)
    if kind == "choice":
        return choice(src, where, string(src, where, value), choices, alternatives=True)
    if kind == "robust":        # older project files: true means soft_l1
        if is_bool(value):
            return "soft_l1" if value else None
        if not isinstance(value, str):
            raise ConfigError(f"{src}: '{where}' must be a string, got {show(value)} "
                              f"({', '.join(map(repr, _LOSSES))})")
        return choice(src, where, value, _LOSSES)
    if kind == "reals":
        items = value if isinstance(value, list) else [value]
        return [real(src, where, v) for v in items]
    if kind == "offset":
        return value if isinstance(value, str) else real(src, where, value)
    return string(src, where, value)


def _section(src: str, sec: str, body: dict[str, Any], base: Path) -> dict[str, Any]:
    """The keys of a section, checked, paths resolved (as :attr:`Project.stages` holds them)."""
    known = list(_PROJECT_KEYS) if sec == "project" else SECTIONS[sec].keys()
    kinds = {} if sec == "project" else {n: s for n, (_, s) in specs(SECTIONS[sec].options).items()}
    opts: dict[str, Any] = {}
    for key, value in body.items():
        reject_unknown(src, sec, (key,), known, qualified=False)
        where = f"{sec}.{key}"
        s = kinds.get(key)
        if key in _PATH_LISTS:
            value = _paths(src, where, value, base)
        elif sec == "project" and key not in _PATH_KEYS:
            value = string(src, where, value)
        elif sec == "project" or s.kind == "path":
            value = (base / string(src, where, value)).resolve()
            if key in ("rig", "truth", "channels") and not value.exists():
                raise ConfigError(f"{src}: '{where}': {value}: file not found")
        else:
            value = _option(src, where, s.kind, value, s.choices)
        opts[key] = value
    return opts


def stage_options(src: str, sec: str, given: dict[str, Any]) -> Any:
    """The options dataclass of a stage section from its checked keys.

    Raises
    ------
    ConfigError
        A value the stage rejects: ``project.toml: [tables] --zeta-tol must be …``.
    """
    section = SECTIONS[sec]
    names = specs(section.options)
    values = {k: v for k, v in given.items() if k in names}
    if sec == "friction.emulator":      # each log's machine: its key
        values["component"] = ["im"] * len(given.get("im", [])) + ["pmsm"] * len(given.get("pmsm", []))
    try:
        return section.options(**section.fixed, **values)
    except InputError as exc:
        raise ConfigError(f"{src}: [{sec}] {exc}") from None


def load_project(path: str | Path) -> Project:
    """Read and check a project file.

    Raises
    ------
    ConfigError
        Missing file, TOML syntax error, unknown key (with the closest valid one), a value of the
        wrong type or that its stage rejects, or a named input file that does not exist
        (:mod:`rptcal.io.config`).
    """
    path = Path(path)
    src, doc = read_toml(path, "a project file")
    sections = _flatten(doc, src)
    if "project" not in sections or "name" not in sections["project"]:
        raise ConfigError(f"{src}: missing [project] name")
    base = path.resolve().parent
    parsed = {sec: _section(src, sec, body, base) for sec, body in sections.items()}
    proj = parsed.pop("project")
    name = proj["name"]
    if not name or any(c in name for c in "/\\ ") or name.startswith("."):
        raise ConfigError(f"{src}: 'project.name' must be a plain name without spaces or slashes, "
                          f"got {name!r}")
    options = {sec: stage_options(src, sec, opts) for sec, opts in parsed.items()}
    skipped: dict[str, str] = {}
    for sec, section in SECTIONS.items():
        if sec in parsed and not any(k in parsed[sec] for k in section.inputs):
            names = " or ".join(f"'{k}'" for k in section.inputs)
            skipped[sec] = f"[{sec}] names no input ({names}); stage skipped"
            del parsed[sec], options[sec]
    return Project(path=path.resolve(), name=name, rig=proj.get("rig"),
                   bundles=proj.get("bundles", base / "bundles"),
                   reports=proj.get("reports", base / "reports"),
                   work=proj.get("work", base / "build"), truth=proj.get("truth"), stages=parsed,
                   skipped=skipped, options=options)
