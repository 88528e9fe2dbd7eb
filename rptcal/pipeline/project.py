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
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rptcal.errors import ConfigError

_SCHEMA: dict[str, dict[str, type | tuple]] = {
    "project": {"name": str, "rig": str, "bundles": str, "reports": str, "work": str, "truth": str},
    "tables": {"cfd": list, "zeta_tol": float, "channels": str, "strict": bool},
    "friction.hydraulic": {"logs": list, "channels": str, "robust": bool, "offset_from": list},
    "friction.emulator": {"im": list, "pmsm": list, "channels": str, "robust": bool},
    "inertia.hydraulic": {"logs": list, "channels": str, "omega_end": float},
    "inertia.emulator": {"logs": list, "channels": str, "omega_end": float},
    "dtc": {"logs": list, "channels": str, "reference": str},
    "emulate": {"scenarios": list, "plant": str},
}
#: The inputs of each stage section: a section without any of them names no input and is skipped.
_INPUT_KEYS: dict[str, tuple[str, ...]] = {
    "tables": ("cfd",),
    "friction.hydraulic": ("logs",),
    "friction.emulator": ("im", "pmsm"),
    "inertia.hydraulic": ("logs",),
    "inertia.emulator": ("logs",),
    "dtc": ("logs",),
    "emulate": ("scenarios",),
}
_PATH_KEYS = {"rig", "bundles", "reports", "work", "truth", "channels", "plant"}
_PATH_LISTS = {"cfd", "logs", "im", "pmsm", "scenarios", "offset_from"}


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

    def stage(self, key: str) -> dict[str, Any] | None:
        """The options of a stage section (``tables``, ``friction.hydraulic``…) or None.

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
    close = difflib.get_close_matches(key, known, n=1)
    return f" (did you mean '{close[0]}'?)" if close else f" (known: {', '.join(known)})"


def _flatten(doc: dict[str, Any], src: str) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for top, value in doc.items():
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: '{top}' must be a table{_suggest(top, list(_SCHEMA))}")
        if top in _SCHEMA:
            out[top] = value
            continue
        subs = {k: v for k, v in value.items() if isinstance(v, dict)}
        known_subs = [s.split(".", 1)[1] for s in _SCHEMA if s.startswith(top + ".")]
        if not known_subs:
            tops = sorted({s.split(".")[0] for s in _SCHEMA})
            raise ConfigError(f"{src}: unknown table '[{top}]'{_suggest(top, tops)}")
        extra = [k for k in value if k not in subs]
        if extra:
            raise ConfigError(f"{src}: unknown key '{top}.{extra[0]}'"
                              f"{_suggest(extra[0], known_subs)}")
        for sub, body in subs.items():
            full = f"{top}.{sub}"
            if full not in _SCHEMA:
                raise ConfigError(f"{src}: unknown table '[{full}]'{_suggest(sub, known_subs)}")
            out[full] = body
    return out


def load_project(path: str | Path) -> Project:
    """Read and check a project file.

    Raises
    ------
    ConfigError
        Missing file, TOML syntax error, unknown key (with the closest valid one), a value of the
        wrong type, or a named input file that does not exist.
    """
    path = Path(path)
    src = str(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{src}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: TOML syntax error: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{src}: cannot read ({exc})") from None
    sections = _flatten(doc, src)
    if "project" not in sections or "name" not in sections["project"]:
        raise ConfigError(f"{src}: missing [project] name")
    base = path.resolve().parent
    parsed: dict[str, dict[str, Any]] = {}
    for sec, body in sections.items():
        schema = _SCHEMA[sec]
        opts: dict[str, Any] = {}
        for key, value in body.items():
            if key not in schema:
                raise ConfigError(f"{src}: unknown key '{sec}.{key}'{_suggest(key, list(schema))}")
            want = schema[key]
            if want is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
                raise ConfigError(f"{src}: '{sec}.{key}' must be a {want.__name__}, got {value!r}")
            if key in _PATH_LISTS:
                if not value or not all(isinstance(v, str) for v in value):
                    raise ConfigError(f"{src}: '{sec}.{key}' must be a non-empty list of paths")
                value = [(base / v).resolve() for v in value]
                for p in value:
                    if not p.exists():
                        raise ConfigError(f"{src}: '{sec}.{key}': {p}: file not found")
            elif key in _PATH_KEYS:
                value = (base / value).resolve()
                if key in ("rig", "truth", "channels") and not value.exists():
                    raise ConfigError(f"{src}: '{sec}.{key}': {value}: file not found")
            opts[key] = value
        parsed[sec] = opts
    proj = parsed.pop("project")
    name = proj["name"]
    if not name or any(c in name for c in "/\\ ") or name.startswith("."):
        raise ConfigError(f"{src}: 'project.name' must be a plain name without spaces or slashes, "
                          f"got {name!r}")
    if "dtc" in parsed and parsed["dtc"].get("reference", "shaft") not in ("shaft", "airgap"):
        raise ConfigError(f"{src}: 'dtc.reference' must be 'shaft' or 'airgap', "
                          f"got {parsed['dtc']['reference']!r}")
    skipped: dict[str, str] = {}
    for sec, keys in _INPUT_KEYS.items():
        if sec in parsed and not any(k in parsed[sec] for k in keys):
            names = " or ".join(f"'{k}'" for k in keys)
            skipped[sec] = f"[{sec}] names no input ({names}); stage skipped"
            del parsed[sec]
    return Project(path=path.resolve(), name=name, rig=proj.get("rig"),
                   bundles=proj.get("bundles", base / "bundles"),
                   reports=proj.get("reports", base / "reports"),
                   work=proj.get("work", base / "build"), truth=proj.get("truth"), stages=parsed,
                   skipped=skipped)
