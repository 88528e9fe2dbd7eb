"""``rptcal bundle export BUNDLE --format c -o DIR``: the emulator step of a bundle as C99 sources.

The C step is a hand-written port of the Python step (``rptcal/codegen/c/*.c``, one function per
Python function of :mod:`rptcal.runtime`) on the same two flat buffers. What depends on the bundle
is generated here:

* ``rptcal_params.c`` — the parameter buffer ``P`` of each exported mode, packed by the Python
  runtime itself (:func:`rptcal.runtime.step.pack_emulator` with the export's
  :class:`~rptcal.runtime.options.EmulatorOptions`), as exact hexadecimal constants, with the
  bundle's name, version, ``content_sha256`` and the options. The fallhead is one slot
  (``CON_BASE + C_FALLHEAD``) that ``rptcal_init`` sets; :func:`mode_buffer` checks that nothing
  else in ``P`` depends on it;
* ``rptcal_layout.h`` — every slot constant, from the Python modules (:mod:`rptcal.codegen.c_layout`);
* ``rptcal_config.h`` — the buffer sizes, the fault bits and the bundle's identity;
* ``README.md`` — what it is, the API, the hash, the options, how to call it at 1 kHz.

The folder is written atomically (no partial output on an error) and carries the output marker of
:mod:`rptcal.commands.outputs`, so ``--force`` replaces only an earlier export.
"""

from __future__ import annotations

import dataclasses
import json
import math
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from rptcal.codegen.c_layout import c_array, c_double, c_string, layout_header
from rptcal.conventions import MODES
from rptcal.errors import BundleError, ComputationError, InputError

__all__ = ["MODE_INDEX", "TEMPLATE_FILES", "LIBRARY_SOURCES", "HEADERS", "ExportIdentity",
           "export_params", "mode_buffer", "c_sources_from_params", "c_sources",
           "check_c_output", "write_c_sources"]

#: The C mode constants (``RPTCAL_PUMP``, ``RPTCAL_TURBINE``) of each mode.
MODE_INDEX = {"pump": 0, "turbine": 1}
#: The hand-written files, copied as they are (package data of rptcal.codegen).
TEMPLATE_FILES = ("rptcal_emulator.h", "rptcal_internal.h", "rptcal_hydraulics.c",
                  "rptcal_emulator.c", "rptcal_example.c", "Makefile")
#: The C files of the step (what an FMU or a target build compiles; the example is not one).
LIBRARY_SOURCES = ("rptcal_hydraulics.c", "rptcal_emulator.c", "rptcal_params.c")
#: The headers the library sources need.
HEADERS = ("rptcal_emulator.h", "rptcal_config.h", "rptcal_layout.h", "rptcal_internal.h")
#: The command name in the output folder's marker.
COMMAND = "bundle export"
#: A second fallhead at which the buffer is packed to check that only its slot changes [m].
_PROBE_FALLHEAD = 7.25


@dataclass(frozen=True)
class ExportIdentity:
    """What the sources say about the bundle they were made from.

    Attributes
    ----------
    name : str
        The bundle's name.
    version : int
        Its version N.
    content_sha256 : str
        Its content hash (64 hex digits).
    source : str
        The bundle file's name.
    """

    name: str
    version: int
    content_sha256: str
    source: str


def _template(name: str) -> str:
    return (resources.files("rptcal.codegen") / "c" / name).read_text(encoding="utf-8")


def export_params(bundle, modes: Sequence[str] = MODES) -> dict[str, Any]:
    """The emulator parameters of each mode, and a check that the step has all it needs.

    Parameters
    ----------
    bundle : rptcal.bundle.Bundle
        A loaded bundle.
    modes : sequence of {"pump", "turbine"}
        The modes to export.

    Returns
    -------
    dict
        ``{mode: EmulatorParams}`` (packed at fallhead 0; ``rptcal_init`` sets it).

    Raises
    ------
    BundleError
        A group the step needs is missing (the mode's tables, friction, inertia: as
        :meth:`rptcal.runtime.params.EmulatorParams.from_bundle` says; the DTC calibration of
        each drive, which the exported step requires), naming it.
    """
    from rptcal.bundle.layout import dtc_group
    from rptcal.runtime.params import EmulatorParams

    if not modes:
        raise InputError("C export: no mode to export (expected 'pump' and/or 'turbine')")
    out = {}
    for mode in modes:
        if mode not in MODE_INDEX:
            raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
        out[mode] = EmulatorParams.from_bundle(bundle, mode, 0.0)
    for i, cal in enumerate(out[modes[0]].dtc):
        if cal is None:
            raise BundleError(f"{bundle.path}: no group {dtc_group(i + 1)} (the exported step "
                              f"needs the DTC calibration of drive {i + 1}; run calibrate-dtc "
                              "and rebuild the bundle)")
    return out


def _pack(params, options) -> list[float]:
    from rptcal.runtime.lookup import Pack
    from rptcal.runtime.step import EMULATOR_SIZE, pack_emulator

    pack = Pack(EMULATOR_SIZE)
    pack_emulator(pack, params, options)
    return pack.values().tolist()


def mode_buffer(params, options) -> list[float]:
    """The parameter buffer of one mode, packed by the Python runtime, with the fallhead slot 0.

    The buffer is packed at two fallheads to check that only the slot ``CON_BASE + C_FALLHEAD``
    changes (the C step sets it at ``rptcal_init``).

    Parameters
    ----------
    params : rptcal.runtime.params.EmulatorParams
        The mode's parameters.
    options : rptcal.runtime.options.EmulatorOptions
        The runtime options.

    Returns
    -------
    list of float

    Raises
    ------
    ComputationError
        Another slot depends on the fallhead (the export could not set it at run time).
    """
    from rptcal.runtime.conduit import C_FALLHEAD, CON_BASE

    slot = CON_BASE + C_FALLHEAD
    base = _pack(dataclasses.replace(params, fallhead=0.0), options)
    probe = _pack(dataclasses.replace(params, fallhead=_PROBE_FALLHEAD), options)
    moved = [i for i, (a, b) in enumerate(zip(base, probe, strict=False)) if i != slot
             and not (a == b or (math.isnan(a) and math.isnan(b)))]
    if len(base) != len(probe) or moved or probe[slot] != _PROBE_FALLHEAD:
        where = f"slot {moved[0]}" if moved else "the buffer size"
        raise ComputationError(f"C export: {where} of the {params.mode}-mode parameter buffer "
                               "depends on the fallhead; the exported step sets only slot "
                               f"{slot} at rptcal_init")
    return base


def _options_json(options) -> str:
    return json.dumps(dataclasses.asdict(options), sort_keys=False)


def _config_header(identity: ExportIdentity, buffers: Mapping[str, list[float]], options) -> str:
    from rptcal.runtime.safety import FAULT_LAMBDA, FAULT_NONFINITE, FAULT_OVERSPEED
    from rptcal.runtime.step import EMULATOR_SIZE, ES_SIZE

    p_size = max([EMULATOR_SIZE, *(len(b) for b in buffers.values())])
    lines = [
        "/*",
        " * rptcal_config.h - generated by rptcal: the buffer sizes, the fault bits and the identity",
        f" * of the bundle {identity.name} version {identity.version}. Do not edit.",
        " */",
        "#ifndef RPTCAL_CONFIG_H",
        "#define RPTCAL_CONFIG_H",
        "",
        "/* doubles in the parameter buffer (the larger mode) and in the state buffer */",
        f"#define RPTCAL_P_SIZE {p_size}",
        f"#define RPTCAL_S_SIZE {ES_SIZE}",
        "",
        "/* fault bits of rptcal_output.fault and rptcal_fault() (rptcal/runtime/safety.py) */",
        f"#define RPTCAL_FAULT_NONFINITE {FAULT_NONFINITE}",
        f"#define RPTCAL_FAULT_OVERSPEED {FAULT_OVERSPEED}",
        f"#define RPTCAL_FAULT_LAMBDA {FAULT_LAMBDA}",
        "",
        "/* the bundle and the options */",
        f"#define RPTCAL_BUNDLE_NAME {c_string(identity.name)}",
        f"#define RPTCAL_BUNDLE_VERSION {int(identity.version)}",
        f"#define RPTCAL_BUNDLE_SHA256 {c_string(identity.content_sha256)}",
        f"#define RPTCAL_DT ({c_double(options.dt)})  /* {options.dt!r} s */",
        *(f"#define RPTCAL_HAS_{m.upper()} {1 if m in buffers else 0}" for m in MODE_INDEX),
        "",
        "#endif /* RPTCAL_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def _params_source(identity: ExportIdentity, buffers: Mapping[str, list[float]], options,
                   rptcal_version: str) -> str:
    head = [
        "/*",
        f" * rptcal_params.c - the parameters of bundle {identity.name} version {identity.version}",
        f" * (content_sha256 {identity.content_sha256}),",
        f" * generated by rptcal {rptcal_version}. Do not edit: export the bundle again.",
        " *",
        " * Each mode's buffer P was packed by rptcal.runtime.step.pack_emulator with the options",
        " * below and the fallhead 0 (rptcal_init sets the slot CON_BASE + C_FALLHEAD); the values",
        " * are C99 hexadecimal floating constants, which convert exactly.",
        f" * options: {_options_json(options)}",
        " */",
        "#include <math.h>",
        "#include <stddef.h>",
        "",
        '#include "rptcal_emulator.h"',
        '#include "rptcal_internal.h"',
        "",
        f"const char rptcal_param_sha256[] = {c_string(identity.content_sha256)};",
        f"const char rptcal_param_name[] = {c_string(identity.name)};",
        f"const int rptcal_param_version = {int(identity.version)};",
        f"const char rptcal_param_options[] = {c_string(_options_json(options))};",
        f"const double rptcal_param_dt = {c_double(options.dt)};",
        "",
    ]
    body = []
    for mode in MODE_INDEX:
        if mode in buffers:
            body.append(f"/* {mode} mode: {len(buffers[mode])} slots */")
            body.append(c_array(f"P_{mode}", buffers[mode]))
    pointers = ", ".join(f"P_{m}" if m in buffers else "NULL" for m in MODE_INDEX)
    lengths = ", ".join(str(len(buffers[m])) if m in buffers else "0" for m in MODE_INDEX)
    tail = [f"const double *const rptcal_param_buffers[2] = {{{pointers}}};",
            f"const int rptcal_param_lengths[2] = {{{lengths}}};", ""]
    return "\n".join(head) + "\n".join(body) + "\n" + "\n".join(tail)


def _options_table(options) -> str:
    rows = ["| option | value |", "|---|---|"]
    units = {"dt": " s", "derivative_filter": " s", "lambda_fault_time": " s",
             "fault_ramp_time": " s", "observer_bandwidth": " Hz", "shaft_noise": " N·m",
             "drive_lag": " s"}
    from rptcal.runtime.options import BANDWIDTH_ANGLE, BANDWIDTH_SHAFT, DEFAULT_DRIVE_LAG

    defaults = {"observer_bandwidth": f"default: {BANDWIDTH_SHAFT:g} Hz for a drivetrain whose "
                f"IM/AF-PMSM inertia split the bundle knows (so that the shaft torque can be "
                f"used), else {BANDWIDTH_ANGLE:g} Hz",
                "drive_lag": "default: each drive's lag identified in the bundle, else "
                f"{DEFAULT_DRIVE_LAG * 1e3:g} ms"}
    for k, v in dataclasses.asdict(options).items():
        if v is None:
            shown = defaults.get(k, "default")
        elif isinstance(v, bool):
            shown = str(v).lower()
        elif isinstance(v, float):
            shown = f"{v:g}{units.get(k, '')}"
        else:
            shown = str(v)
        rows.append(f"| `{k}` | {shown} |")
    return "\n".join(rows)


def _struct_size(p_size: int, s_size: int) -> str:
    """The size of ``rptcal_emulator`` for the README (its two buffers of doubles) [MiB or KiB]."""
    size = 8.0 * (p_size + s_size)
    return f"{size / 2**20:.2f} MiB" if size >= 2**20 else f"{size / 2**10:.1f} KiB"


def c_sources_from_params(params_by_mode: Mapping[str, Any], options,
                          identity: ExportIdentity) -> dict[str, bytes]:
    """The files of a C export of these parameters (name → content).

    Parameters
    ----------
    params_by_mode : mapping
        ``{mode: EmulatorParams}`` of the modes to export (the fallhead is not used).
    options : rptcal.runtime.options.EmulatorOptions
        The runtime options the buffers are packed with.
    identity : ExportIdentity
        The bundle the parameters came from.

    Returns
    -------
    dict
        File name → bytes, every file of the folder (templates and generated files).
    """
    from rptcal.provenance import creator_version
    from rptcal.runtime.step import EMULATOR_SIZE, ES_SIZE

    buffers = {m: mode_buffer(params_by_mode[m], options) for m in MODE_INDEX
               if m in params_by_mode}
    if not buffers:
        raise InputError("C export: no mode to export (expected 'pump' and/or 'turbine')")
    version = creator_version()
    files = {name: _template(name) for name in TEMPLATE_FILES}
    files["rptcal_layout.h"] = layout_header([("RPTCAL_PI", math.pi)])
    files["rptcal_config.h"] = _config_header(identity, buffers, options)
    files["rptcal_params.c"] = _params_source(identity, buffers, options, version)
    p_size = max([EMULATOR_SIZE, *(len(b) for b in buffers.values())])
    readme = string.Template(_template("README.md.in")).substitute(
        name=identity.name, version=identity.version, sha256=identity.content_sha256,
        source=identity.source, rptcal_version=version,
        modes=", ".join(f"{m} (`RPTCAL_{m.upper()}`)" for m in buffers),
        dt_ms=f"{options.dt * 1e3:g}", p_size=p_size,
        struct_size=_struct_size(p_size, ES_SIZE), options_table=_options_table(options))
    files["README.md"] = readme
    return {name: text.encode("utf-8") for name, text in files.items()}


def _load(bundle):
    from rptcal.bundle import Bundle, load

    return bundle if isinstance(bundle, Bundle) else load(bundle)


def c_sources(bundle, *, options=None, modes: Sequence[str] = MODES) -> dict[str, bytes]:
    """The files of the C export of a bundle (name → content), nothing written.

    Parameters
    ----------
    bundle : path or rptcal.bundle.Bundle
        The bundle (a path is loaded and verified).
    options : rptcal.runtime.options.EmulatorOptions, optional
        Runtime options (default: ``EmulatorOptions()``, the Python step API's defaults).
    modes : sequence of str
        The modes to export (default both; ``rptcal_init`` refuses the others).

    Returns
    -------
    dict
        File name → bytes (see :data:`LIBRARY_SOURCES` and :data:`HEADERS` for what a build
        compiles).

    Raises
    ------
    BundleError
        The bundle lacks what the step needs (names it).
    """
    from rptcal.runtime.options import EmulatorOptions

    b = _load(bundle)
    opts = options if options is not None else EmulatorOptions()
    params = export_params(b, tuple(modes))
    identity = ExportIdentity(name=b.name, version=b.version, content_sha256=b.content_sha256,
                              source=Path(b.path).name)
    return c_sources_from_params(params, opts, identity)


def check_c_output(out: str | Path, bundle_path: str | Path | None, *, force: bool) -> None:
    """Check the output folder of a C export before any work.

    Parameters
    ----------
    out : path
        The folder.
    bundle_path : path or None
        The bundle file (it may not lie in the folder).
    force : bool
        ``--force``: an earlier C export (by its marker) may be replaced.

    Raises
    ------
    InputError, OutputExistsError
        As :func:`rptcal.commands.outputs.check_output_folder`.
    """
    from rptcal.commands.outputs import check_output_folder

    source = Path(bundle_path) if bundle_path is not None else None
    check_output_folder(out, COMMAND, force=force, replace=True,
                        inputs=[source] if source is not None and source.is_file() else [])


def write_c_sources(bundle, out: str | Path, *, options=None, modes: Sequence[str] = MODES,
                    force: bool = False) -> dict[str, Any]:
    """Write the C export of a bundle into the folder ``out`` (atomically).

    Parameters
    ----------
    bundle : path or rptcal.bundle.Bundle
        The bundle.
    out : path
        The output folder; an existing one is replaced only with ``force`` and only when it is an
        earlier C export (:func:`rptcal.commands.outputs.check_output_folder`).
    options : rptcal.runtime.options.EmulatorOptions, optional
        Runtime options (default ``EmulatorOptions()``).
    modes : sequence of str
        The modes to export.
    force : bool
        Replace an earlier export.

    Returns
    -------
    dict
        ``path`` (the folder), ``format`` (``"c"``), ``bundle``, ``content_sha256``, ``modes``,
        ``files``, ``options``.
    """
    from rptcal.commands.outputs import write_marker
    from rptcal.io.atomic import atomic_dir

    out = Path(out)
    check_c_output(out, getattr(bundle, "path", bundle), force=force)
    b = _load(bundle)
    files = c_sources(b, options=options, modes=modes)
    with atomic_dir(out, force=force) as tmp:
        write_marker(tmp, COMMAND, sorted(files), merge=False)
        for name, data in files.items():
            (tmp / name).write_bytes(data)
    from rptcal.runtime.options import EmulatorOptions

    opts = options if options is not None else EmulatorOptions()
    return {"path": str(out), "format": "c", "bundle": str(b.path),
            "content_sha256": b.content_sha256, "modes": list(modes), "files": sorted(files),
            "options": dataclasses.asdict(opts)}
