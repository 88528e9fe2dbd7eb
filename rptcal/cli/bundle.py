"""``rptcal bundle build|inspect|validate|diff|export``: the parameter bundles."""

from __future__ import annotations

from pathlib import Path

import typer

from rptcal.cli.core import ForceOpt, JsonOpt, app, argument, emit_summary, guarded, option, output_option

bundle_app = typer.Typer(
    name="bundle",
    help=("Parameter bundles (docs/bundle-schema.md): build one immutable, content-hashed HDF5 "
          "file per version "
          "from the stage fragments and the rig, and inspect, validate, compare and export them. "
          "Example: rptcal bundle build build/*.h5 --rig datasets/rig.toml --name calib "
          "-o build/bundles"),
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)
app.add_typer(bundle_app, name="bundle")

#: The bundle a command reads.
_Bundle = argument("Bundle file.", "BUNDLE")


@bundle_app.command("build", help=(
    "Merge stage fragments and the rig into a new bundle version DIR/NAME-vNNNN.h5, N the next "
    "free version in DIR (two builds at once never get the same N; a bundle is never "
    "overwritten, and parent_sha256 is the content hash of version N-1). Two fragments that set "
    "the same attribute or dataset of a group to different values are an error unless --prefer "
    "names the one to keep. The emulator drivetrain friction table (IM + AF-PMSM) and the "
    "eq. (9) friction term (AF-PMSM only with a 'shaft' DTC map, else the drivetrain) are "
    "resolved and recorded. Absent stage groups are a warning (an error with "
    "--require-complete); layout and physics are checked before anything is written. "
    "Example: rptcal bundle build build/tables.h5 build/friction_hyd.h5 build/dtc.h5 "
    "--rig datasets/rig.toml --name calib -o build/bundles"))
@guarded
def _bundle_build(
    fragments: argument("Stage fragments (.h5).", "FRAGMENT", list[Path]),
    rig: option("--rig", help="Rig file (TOML; keys and units: docs/variables.md)."),
    name: option("--name", help="Bundle name (letters, digits, '._-').", kind=str),
    output: output_option("Folder of the bundle versions."),
    prefer: option("--prefer", metavar="FRAGMENT", kind=list[Path] | None,
                   help="Fragment whose values win conflicts (repeatable).") = None,
    require_complete: option("--require-complete", kind=bool, show_default=True,
                             help="Fail unless every stage group is present and resolved.") = False,
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_build  # lazy import keeps --help fast

    summary = bundle_build(fragments, rig=rig, name=name, out_dir=output, prefer=prefer or (),
                           require_complete=require_complete)
    if json_out:
        emit_summary(summary, summary.get("path"))


@bundle_app.command("inspect", help=(
    "Show a bundle: version, hashes, the rig, every parameter with its uncertainty, table sizes "
    "and ranges, and the provenance of every input (on stderr; --json for the summary). "
    "Example: rptcal bundle inspect build/bundles/calib-v0003.h5"))
@guarded
def _bundle_inspect(bundle: _Bundle, json_out: JsonOpt = False) -> None:
    from rptcal.commands.bundle import bundle_inspect  # lazy import keeps --help fast

    summary = bundle_inspect(bundle)
    if json_out:
        emit_summary(summary)


@bundle_app.command("validate", help=(
    "Check a bundle: the content hash, the schema name and version, the layout and the physics "
    "of docs/bundle-schema.md (strictly increasing breakpoints, 0 < eta <= 1 where finite, J > 0, alpha, "
    "beta >= 0, a finite DTC map, consistent shapes, the eq. (9) friction term). Exits 1 with "
    "the reason on any failure. --chain also checks the parent chain: each version's "
    "parent_sha256 must be the content_sha256 of the previous version lying beside it. "
    "Example: rptcal bundle validate build/bundles/calib-v0003.h5 --chain"))
@guarded
def _bundle_validate(
    bundle: _Bundle,
    require_complete: option("--require-complete", kind=bool, show_default=True,
                             help="Also fail when a stage group is absent or unresolved.") = False,
    chain: option("--chain", kind=bool, show_default=True, help="Also check the parent chain "
                  "down the earlier versions in the same folder.") = False,
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_validate  # lazy import keeps --help fast
    from rptcal.errors import BundleError

    summary = bundle_validate(bundle, require_complete=require_complete, chain=chain)
    if json_out:
        emit_summary(summary)
    if not summary["valid"]:
        raise BundleError(summary["error"])


@bundle_app.command("diff", help=(
    "Compare two bundles: every changed parameter (old -> new, relative change), every changed "
    "table by its largest absolute change (and shape changes), added and removed items, and "
    "changed inputs. Example: rptcal bundle diff build/bundles/calib-v0002.h5 "
    "build/bundles/calib-v0003.h5"))
@guarded
def _bundle_diff(a: argument("The old bundle.", "A"), b: argument("The new bundle.", "B"),
                 json_out: JsonOpt = False) -> None:
    from rptcal.commands.bundle import bundle_diff  # lazy import keeps --help fast

    summary = bundle_diff(a, b)
    if json_out:
        emit_summary(summary)


def _export_format(value: str | None) -> str | None:
    if value is not None and value not in ("mat", "json", "c", "fmu"):
        raise typer.BadParameter(f"{value!r} is not one of 'mat', 'json', 'c', 'fmu'")
    return value


@bundle_app.command("export", help=(
    "Export a (valid) bundle as MATLAB .mat (v5, compressed: nested structs tables.pump.runner1 "
    "etc., each table as the breakpoint vectors and table data of a Simulink n-D Lookup Table, "
    "rows along Breakpoints 1, with Ch_filled/eta_filled free of NaN; see the 'layout' fields) "
    "or as JSON (NaN -> null), or (--format c) as a folder of portable C99 sources of the "
    "emulator step with the bundle's parameters, both modes, its content_sha256, a Makefile and a "
    "README (docs/realtime-target.md), or (--format fmu, or a .fmu output) as an FMI 2.0 "
    "co-simulation FMU of the step with inputs omega1, omega2, tau_shaft1, tau_shaft2, parameters "
    "mode and fallhead and the setpoints as outputs (binaries for this host when a C compiler is "
    "present, else a source FMU and a warning). A .mat export also writes NAME_init.m, which makes "
    "Simulink.Breakpoint and Simulink.LookupTable objects. The format defaults to the output's "
    "suffix. "
    "Example: rptcal bundle export build/bundles/calib-v0003.h5 --format mat -o build/calib.mat; "
    "rptcal bundle export build/bundles/calib-v0003.h5 --format c -o build/calib-c"))
@guarded
def _bundle_export(
    bundle: _Bundle,
    output: output_option("File to write (.mat or .json), or the folder of the C sources."),
    fmt: option("--format", metavar="mat|json|c|fmu", callback=_export_format, kind=str | None,
                help="Output format [default: from the suffix].") = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_export  # lazy import keeps --help fast

    summary = bundle_export(bundle, output, fmt, force=force)
    if json_out:
        emit_summary(summary, summary.get("path", output))


