"""Run every stage of a project: tables, friction, inertia, DTC, bundle, scenarios, report.

Before any stage runs, every input is checked (:func:`check_inputs`): each named file exists
and is readable, the rig file, the channel maps, every scenario (and its speeds against the
rig's ``omega_max``), the plant file and the truth file parse, so a typo costs no stage and no
bundle version.

Each stage writes its output into the project's work folder and records a cache key and the
SHA-256 of its outputs beside it (:mod:`rptcal.pipeline.cache`); a stage whose input files (by
SHA-256) and options are unchanged and whose outputs are still the files it wrote is skipped,
and the pipeline says so. An output changed since (an edited fragment) reruns its stage, with an
info line saying why. Stages run in dependency order, and a stage that consumes another's
fragment lists that fragment among its inputs, so a change propagates downstream.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rptcal.commands.outputs import check_output_folder, write_marker
from rptcal.console import info
from rptcal.errors import ConfigError
from rptcal.io.atomic import atomic_write_text
from rptcal.options.spec import values
from rptcal.pipeline.cache import key_path, remember, stage_key, stage_state
from rptcal.pipeline.project import SECTIONS, Project, load_project

#: The keys naming input files of every stage section (``cfd``, ``logs``, ``im``…).
INPUT_KEYS = tuple(dict.fromkeys(k for sec in SECTIONS.values() for k in sec.inputs))


@dataclass
class StageResult:
    """What one stage did."""

    name: str
    output: Path
    skipped: bool
    seconds: float


class _Runner:
    def __init__(self, project: Project, *, force: bool) -> None:
        self.project = project
        self.force = force
        self.results: list[StageResult] = []
        self.work = project.work
        #: output → key of the stage that wrote (or verified) it in this run
        self.keys: dict[Path, str] = {}

    def stage(self, name: str, output: Path, inputs: list[Path], options: dict[str, Any],
              run: Callable[[], Any], *, key_file: Path | None = None,
              extra_outputs: Sequence[Path] = ()) -> Path:
        key = stage_key(name, inputs, options, produced=self.keys)
        outputs = [output, *extra_outputs]
        state, reason = stage_state(outputs, key, key_file=key_file)
        if not self.force and state == "fresh":
            info(f"pipeline: {name}: inputs, options and output unchanged, skipped "
                 f"({output.name})")
            self.results.append(StageResult(name, output, True, 0.0))
            self.keys.update(dict.fromkeys(outputs, key))
            return output
        if state == "edited" and not self.force:
            info(f"pipeline: {name}: {reason}; not trusted, the stage runs again")
        info(f"pipeline: {name} …")
        t0 = time.perf_counter()
        run()
        dt = time.perf_counter() - t0
        remember(outputs, key, key_file=key_file)
        self.keys.update(dict.fromkeys(outputs, key))
        info(f"pipeline: {name}: done in {dt:.1f} s → {output}")
        self.results.append(StageResult(name, output, False, dt))
        return output


def _rig_inputs(project: Project) -> list[Path]:
    return [project.rig] if project.rig else []


def _work_files(project: Project) -> list[str]:
    """Every file the pipeline may write into its work folder (relative), cache keys included."""
    names = []
    if project.stage("tables") is not None:
        names.append("tables.h5")
    for setup in ("hydraulic", "emulator"):
        if project.stage(f"friction.{setup}") is not None:
            names.append(f"friction_{setup}.h5")
        if project.stage(f"inertia.{setup}") is not None:
            names.append(f"inertia_{setup}.h5")
    if project.stage("dtc") is not None:
        names.append("dtc.h5")
    names.append("bundle.json")
    if (opt := project.stage("emulate")) is not None:
        names += [f"runs/{scen.stem}.parquet" for scen in opt["scenarios"]]
    keys = [key_path(Path(n)).as_posix() for n in names]
    runs = [n[: -len(".parquet")] + ".json" for n in names if n.startswith("runs/")]
    return [*names, *keys, *runs, REPORT_KEY]


#: The report's cache key, in the work folder (the report folder holds only the report).
REPORT_KEY = "report.key"


def _legacy_work(folder: Path) -> set[str] | None:
    """The files of a work folder written by a pipeline without the output marker, or None.

    An output of such a pipeline is recognised by its cache key ``<output>.key`` beside it (and a
    run by the key of its ``.parquet``, which also covers the summary ``.json``).
    """
    known: set[str] = set()
    for key in folder.rglob("*.key"):
        rel = key.relative_to(folder).as_posix()
        out = rel[: -len(".key")]
        known |= {rel, out}
        if out.startswith("runs/") and out.endswith(".parquet"):
            known.add(out[: -len(".parquet")] + ".json")
    return known or None


def _named_files(project: Project) -> Iterator[tuple[str, Path]]:
    """Every input file of the project with the key that names it (``tables.cfd``…)."""
    for key in ("rig", "truth"):
        if (p := getattr(project, key)) is not None:
            yield f"project.{key}", p
    for sec, opts in project.stages.items():
        for key, value in opts.items():
            for p in value if isinstance(value, list) else [value]:
                if isinstance(p, Path) and key in (*INPUT_KEYS, "channels", "plant"):
                    yield f"{sec}.{key}", p


def check_inputs(project: Project) -> None:
    """Check every input of a project before any stage runs (issue #14).

    Every named file must exist, be a file and be readable; the rig file, the channel maps,
    the scenarios (and their reference speeds against the rig's ``omega_max``), the plant file
    and the truth file must parse. The logs and CFD sets are read by their stages.

    Parameters
    ----------
    project : Project
        The parsed project file.

    Raises
    ------
    ConfigError
        The first problem, naming the project key and the file.
    """
    from rptcal.errors import RptcalError
    from rptcal.io.channels import load_channel_map
    from rptcal.rig import load_rig
    from rptcal.runtime.plant_file import load_plant
    from rptcal.runtime.scenario import load_scenario

    src = str(project.path)
    for where, p in _named_files(project):
        if not p.exists():
            raise ConfigError(f"{src}: '{where}': {p}: file not found")
        if not p.is_file():
            raise ConfigError(f"{src}: '{where}': {p}: is a folder, not a file")
        try:
            with open(p, "rb") as fh:
                fh.read(1)
        except OSError as exc:
            raise ConfigError(f"{src}: '{where}': {p}: cannot read "
                              f"({exc.strerror or exc})") from None

    def _parse(where: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except ConfigError:
            raise
        except RptcalError as exc:   # the loader's one line, as a project error
            raise ConfigError(f"{src}: '{where}': {exc}") from None

    rig = _parse("project.rig", lambda: load_rig(project.rig))
    for sec, opts in project.stages.items():
        if "channels" in opts:
            _parse(f"{sec}.channels", lambda p=opts["channels"]: load_channel_map(p))
    if (opt := project.stage("emulate")) is not None:
        for scen in opt["scenarios"]:
            sc = _parse("emulate.scenarios", lambda p=scen: load_scenario(p))
            sc.check_rig(rig)
        if "plant" in opt:
            _parse("emulate.plant", lambda: load_plant(opt["plant"]))
    if project.truth is not None:
        _check_truth_file(project)


def _check_truth_file(project: Project) -> None:
    """The truth file parses as a JSON object with the groups of the project's stages."""
    p = project.truth
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{p}: not a truth.json of rptcal synth (a JSON object with "
                          f"'friction' and 'inertia'), got a {type(doc).__name__}")
    for sec in project.stages:
        group, _, setup = sec.partition(".")
        if group in ("friction", "inertia") and setup:
            node = doc.get(group)
            if not isinstance(node, dict) or not isinstance(node.get(setup), dict):
                missing = group if not isinstance(node, dict) else f"{group}.{setup}"
                raise ConfigError(f"{p}: missing key '{missing}' (the report compares the "
                                  f"[{sec}] results with it)")


def _check_folders(project: Project) -> None:
    """Check the work and report folders before any stage runs (issue #14).

    The work folder must be new, or an earlier work folder of the pipeline (its marker, or the
    cache keys of an older rptcal) as far as the files it writes are concerned, and hold no
    input; the report folder must be new or an earlier report.
    """
    from rptcal.commands.report import _legacy_report

    inputs = project.inputs()
    files = _work_files(project)
    check_output_folder(project.work, "pipeline", force=True, inputs=inputs, writes=files,
                        legacy=_legacy_work)
    check_output_folder(project.reports / project.name, "report", force=True, replace=True,
                        inputs=inputs, legacy=_legacy_report)
    write_marker(project.work, "pipeline", files)


def run_pipeline(project_file: str | Path, *, rerun: bool = False,
                 force: bool | None = None) -> dict[str, Any]:
    """Run the main job of a project file (``rptcal pipeline``).

    Parameters
    ----------
    project_file : str or Path
        The project TOML (see :mod:`rptcal.pipeline.project`).
    rerun : bool
        Rerun every stage (the report included) even when its inputs are unchanged.
    force : bool, optional
        Deprecated name of ``rerun`` (kept for one release).

    Returns
    -------
    dict
        ``bundle`` (path, version, content_sha256), ``runs`` (per scenario: path and the
        emulate summary), ``report`` (index.html path) and ``stages`` (name, skipped, seconds).
    """
    from rptcal.bundle import build as build_bundle
    from rptcal.bundle import load as load_bundle
    from rptcal.commands.build_tables import build_tables
    from rptcal.commands.calibrate_dtc import calibrate_dtc
    from rptcal.commands.emulate import emulate
    from rptcal.commands.fit_friction import fit_friction
    from rptcal.commands.identify_inertia import identify_inertia
    from rptcal.commands.report import report

    if force is not None:
        rerun = rerun or bool(force)
    project = load_project(project_file)
    if project.rig is None:
        raise ConfigError(f"{project.path}: 'project.rig' is required to build a bundle")
    for reason in project.skipped.values():
        info(f"pipeline: {reason}")
    check_inputs(project)   # before anything is written or computed
    _check_folders(project)
    r = _Runner(project, force=rerun)
    options = project.options      # the checked options of each stage (rptcal.options)
    work = project.work
    rig = project.rig
    fragments: list[Path] = []

    if (opt := project.stage("tables")) is not None:
        out = work / "tables.h5"
        ins = [*opt["cfd"], *_rig_inputs(project), *([opt["channels"]] if "channels" in opt else [])]
        o = {k: v for k, v in opt.items() if k != "cfd"}
        fragments.append(r.stage("build-tables", out, ins, o, lambda: build_tables(
            opt["cfd"], rig=rig, output=out, force=True, **values(options["tables"]))))

    fric: dict[str, Path] = {}
    if (opt := project.stage("friction.hydraulic")) is not None:
        out = work / "friction_hydraulic.h5"
        o = {k: v for k, v in opt.items() if k not in ("logs", "offset_from")}
        zero_logs = [*opt.get("offset_from", [])]
        fric["hydraulic"] = r.stage("fit-friction hydraulic", out, [*opt["logs"], *zero_logs], o,
                                    lambda: fit_friction(opt["logs"], output=out, force=True,
                                                         **values(options["friction.hydraulic"])))
        fragments.append(fric["hydraulic"])
    if (opt := project.stage("friction.emulator")) is not None:
        logs = [*opt.get("im", []), *opt.get("pmsm", [])]
        comps = list(options["friction.emulator"].component)
        out = work / "friction_emulator.h5"
        o = {k: v for k, v in opt.items() if k not in ("im", "pmsm")} | {"components": comps}
        fric["emulator"] = r.stage("fit-friction emulator", out, logs, o,
                                   lambda: fit_friction(logs, output=out, force=True,
                                                        **values(options["friction.emulator"])))
        fragments.append(fric["emulator"])

    for setup in ("hydraulic", "emulator"):
        if (opt := project.stage(f"inertia.{setup}")) is None:
            continue
        if setup not in fric and "logs" in opt:
            raise ConfigError(f"{project.path}: [inertia.{setup}] needs [friction.{setup}] "
                              "(eq. 11 uses the friction of the same setup)")
        out = work / f"inertia_{setup}.h5"
        o = {k: v for k, v in opt.items() if k != "logs"}
        steps = opt.get("torque_steps", [])
        fragments.append(r.stage(
            f"identify-inertia {setup}", out, [*opt.get("logs", []), *steps,
                                               *([fric[setup]] if setup in fric else [])], o,
            lambda setup=setup, opt=opt, out=out, steps=steps: identify_inertia(
                opt.get("logs", []), friction=fric.get(setup, []), output=out,
                torque_steps=steps, force=True, **values(options[f"inertia.{setup}"]))))

    if (opt := project.stage("dtc")) is not None:
        reference = options["dtc"].reference
        friction = fric.get("emulator") if reference == "airgap" else None
        if reference == "airgap" and friction is None:
            raise ConfigError(f"{project.path}: dtc.reference = 'airgap' needs [friction.emulator] "
                              "(the IM friction)")
        out = work / "dtc.h5"
        o = {k: v for k, v in opt.items() if k != "logs"}
        fragments.append(r.stage("calibrate-dtc", out, [*opt["logs"], *([friction] if friction else [])],
                                 o, lambda: calibrate_dtc(opt["logs"], output=out, friction=friction,
                                                          force=True, **values(options["dtc"]))))

    # the bundle: a new version only when a fragment or the rig changed
    pointer = work / "bundle.json"
    latest: dict[str, Any] = {}

    def _build() -> None:
        res = build_bundle(fragments, rig, project.name, project.bundles)
        latest.update(res.summary())
        atomic_write_text(pointer, json.dumps({k: str(v) for k, v in res.summary().items()}) + "\n",
                          force=True)

    bundle_opts = {"name": project.name, "bundles": str(project.bundles)}
    r.stage("bundle build", pointer, [*fragments, rig], bundle_opts, _build)
    meta = json.loads(pointer.read_text())
    bundle_path = Path(meta["path"])
    if not bundle_path.exists():  # the bundle was removed by hand: build again
        r.force, saved = True, r.force
        r.stage("bundle build", pointer, [*fragments, rig], bundle_opts, _build)
        r.force = saved
        meta = json.loads(pointer.read_text())
        bundle_path = Path(meta["path"])
    load_bundle(bundle_path)  # verifies hash and schema

    runs: dict[str, dict[str, Any]] = {}
    run_paths: list[Path] = []
    if (opt := project.stage("emulate")) is not None:
        (work / "runs").mkdir(exist_ok=True)
        for scen in opt["scenarios"]:
            out = work / "runs" / f"{scen.stem}.parquet"
            summary_path = out.with_suffix(".json")

            plant = options["emulate"].plant

            def _emulate(scen=scen, out=out, summary_path=summary_path) -> None:
                summary = emulate(bundle_path, scenario=scen, output=out, force=True,
                                  progress=True, **values(options["emulate"]))
                atomic_write_text(summary_path, json.dumps(summary, default=str, indent=1) + "\n",
                                  force=True)

            inputs = [bundle_path, scen] + ([plant] if plant is not None else [])
            r.stage(f"emulate {scen.stem}", out, inputs, {}, _emulate,
                    extra_outputs=[summary_path])
            runs[scen.stem] = {"path": str(out), **json.loads(summary_path.read_text())}
            run_paths.append(out)

    # the report: skipped when the bundle, the runs and the truth are unchanged (by SHA-256)
    report_dir = project.reports / project.name
    index = report_dir / "index.html"
    rep_inputs = [bundle_path, *run_paths, *([project.truth] if project.truth else [])]
    r.stage("report", index, rep_inputs, {"base": str(project.path.parent)},
            lambda: report(bundle_path, run_paths, output=report_dir, truth=project.truth,
                           force=True, base=project.path.parent),
            key_file=work / REPORT_KEY)
    rep = {"index": str(index)}
    return {
        "bundle": {"path": str(bundle_path), "version": int(meta["version"]),
                   "content_sha256": meta["content_sha256"]},
        "runs": runs,
        "report": rep["index"],
        "stages": [{"name": s.name, "skipped": s.skipped, "seconds": round(s.seconds, 3)}
                   for s in r.results],
    }
