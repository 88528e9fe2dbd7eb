"""``bundle export --format fmu``: the emulator step as an FMI 2.0 co-simulation FMU (SPEC §7.3).

The FMU (a zip file, FMI 2.0 §2.3) holds

* ``modelDescription.xml`` (:mod:`rptcal.codegen.fmi.model_description`): inputs ``omega1``,
  ``omega2`` [rad/s], ``tau_shaft1``, ``tau_shaft2`` [N·m] and ``release``; parameters ``mode``
  (enumeration pump/turbine), ``fallhead`` [m] and ``use_shaft_torque``; outputs ``tau_set1``,
  ``tau_set2`` [N·m], ``fault``, ``Q`` [m³/s], ``lambda1``, ``lambda2``, ``tau_h1``, ``tau_h2``
  [N·m], ``extrapolated``, ``inside``; the constant ``bundle_sha256``; the step size of
  ``<DefaultExperiment>`` is the emulator's Δt;
* ``sources/``: the C99 step of ``bundle export --format c`` (:mod:`rptcal.codegen`) with the
  bundle's parameters, the FMI wrapper ``rptcal_fmu.c`` (:mod:`rptcal.codegen.fmi`) and its
  generated ``rptcal_fmu_vars.h``; the C files are listed in ``<SourceFiles>``, so a tool that
  imports source FMUs (Simulink, dSPACE, FMPy) compiles them for its target;
* ``binaries/<platform>/<modelIdentifier>.<so|dylib|dll>`` for the host when a C compiler is found
  (:mod:`rptcal.codegen.fmi.host_build`); without one (or when it fails) the FMU is a source FMU
  and a warning says so;
* ``documentation/README.md``: the C export's README.

The FMU is written atomically and only over an existing file with ``force``.

>>> path, warnings = write_fmu("bundles/rig-v0004.h5", "build/rig.fmu")   # doctest: +SKIP
"""

from __future__ import annotations

import io
import math
import re
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rptcal.codegen.fmi import TEMPLATE_DIR
from rptcal.codegen.fmi.host_build import (
    BuildError,
    build_shared_library,
    find_compiler,
    fmi2_headers,
    host_platform,
)
from rptcal.codegen.fmi.model_description import FmuInfo, guid_for, model_description
from rptcal.codegen.fmi.variables import c_header, variables
from rptcal.console import warn
from rptcal.conventions import MODES as MODES_ALL
from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write_bytes, ensure_can_write

__all__ = ["FMU_SUFFIX", "WRAPPER", "CSources", "c_step", "write_fmu", "fmu_bytes",
           "model_identifier_for"]

#: The suffix of an FMU file.
FMU_SUFFIX = ".fmu"
#: The wrapper's file name in ``sources/`` (and in :data:`rptcal.codegen.fmi.TEMPLATE_DIR`).
WRAPPER = "rptcal_fmu.c"
#: The generated variable header in ``sources/``.
VARS_HEADER = "rptcal_fmu_vars.h"
#: Fixed zip time stamps: the same bundle gives the same sources, byte for byte.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class CSources:
    """The C step of a bundle as the FMU needs it (from ``bundle export --format c``).

    Parameters
    ----------
    files : dict
        File name → content of every ``.c`` and ``.h`` file of the step.
    readme : str
        The export's README (empty when it has none).
    dt : float
        The sample time the parameters were packed for (``rptcal_dt()``) [s].
    name : str
        The bundle's name.
    version : str
        The bundle's version.
    content_sha256 : str
        The bundle's ``content_sha256`` (``rptcal_bundle_sha256()``).
    modes : tuple of str
        The modes in the export.
    """

    files: dict[str, bytes]
    readme: str
    dt: float
    name: str
    version: str
    content_sha256: str
    modes: tuple[str, ...] = MODES_ALL


def c_step(bundle, *, options=None, modes: Sequence[str] = MODES_ALL) -> CSources:
    """The C step of a bundle from the C exporter (:func:`rptcal.codegen.c_export.c_sources`).

    Parameters
    ----------
    bundle : path or rptcal.bundle.Bundle
        The bundle (a path is loaded and verified).
    options : rptcal.runtime.options.EmulatorOptions, optional
        Runtime options (default ``EmulatorOptions()``, those of the Python step API).
    modes : sequence of {"pump", "turbine"}
        The modes to export.

    Returns
    -------
    CSources

    Raises
    ------
    BundleError
        The bundle lacks what the step needs (names it).
    """
    from rptcal.bundle import Bundle, load
    from rptcal.codegen.c_export import HEADERS, LIBRARY_SOURCES, c_sources
    from rptcal.runtime.options import EmulatorOptions

    b = bundle if isinstance(bundle, Bundle) else load(bundle)
    opts = options if options is not None else EmulatorOptions()
    files = c_sources(b, options=opts, modes=tuple(modes))
    step = {n: files[n] for n in (*LIBRARY_SOURCES, *HEADERS)}
    readme = files.get("README.md", b"").decode("utf-8")
    return CSources(files=step, readme=readme, dt=float(opts.dt), name=str(b.name),
                    version=str(b.version), content_sha256=str(b.content_sha256),
                    modes=tuple(modes))


def model_identifier_for(name: str, version: str | int) -> str:
    """The modelIdentifier of a bundle's FMU: ``<name>_v<NNNN>`` as a C identifier.

    Parameters
    ----------
    name : str
        The bundle's name.
    version : str or int
        Its version.

    Returns
    -------
    str
        Letters, digits and ``_``, starting with a letter (e.g. ``synthetic_cr_rpt_v0004``).
    """
    v = f"{int(version):04d}" if str(version).isdigit() else str(version)
    s = re.sub(r"[^A-Za-z0-9_]", "_", f"{name}_v{v}")
    return s if s[:1].isalpha() else f"rptcal_{s}"


def _zip(entries: list[tuple[str, bytes, int]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, data)
    return buf.getvalue()


def fmu_bytes(src: CSources, *, mode: str | None = None, fallhead: float = 5.0,
              compiler: str | None = None, generation_tool: str | None = None
              ) -> tuple[bytes, list[str]]:
    """The FMU of a C step as the bytes of its zip file.

    Parameters
    ----------
    src : CSources
        The C step and what it says of its bundle.
    mode : {"pump", "turbine"}, optional
        Start value of the ``mode`` parameter (default the first mode of the export).
    fallhead : float
        Start value of the ``fallhead`` parameter [m].
    compiler : str, optional
        The C compiler command for the host binary (default ``$CC``, else ``cc``); ``""`` makes a
        source FMU without trying.
    generation_tool : str, optional
        ``generationTool`` (default ``rptcal <version>``).

    Returns
    -------
    (bytes, list of str)
        The zip file and the warnings (not printed).
    """
    if generation_tool is None:
        from rptcal import __version__

        generation_tool = f"rptcal {__version__}"
    mode = src.modes[0] if mode is None else mode
    if mode not in src.modes:
        raise InputError(f"mode = {mode!r}: the export has only {', '.join(src.modes)}")
    identifier = model_identifier_for(src.name, src.version)
    wrapper = (TEMPLATE_DIR / WRAPPER).read_bytes()
    sources = {WRAPPER: wrapper, **src.files}
    c_files = tuple(sorted(n for n in sources if n.endswith(".c")))
    info = FmuInfo(model_identifier=identifier, model_name=f"{src.name} v{src.version} emulator",
                   bundle_name=src.name, bundle_version=str(src.version),
                   content_sha256=src.content_sha256, dt=src.dt, generation_tool=generation_tool,
                   source_files=c_files)
    vs = variables(mode=mode, fallhead=fallhead, bundle_sha256=src.content_sha256)
    draft = model_description(vs, info, guid="{}")
    guid = guid_for([draft.encode(), *(sources[n] for n in sorted(sources))])
    sources[VARS_HEADER] = c_header(vs, guid=guid, model_identifier=identifier).encode()
    xml = model_description(vs, info, guid=guid).encode()
    entries = [("modelDescription.xml", xml, 0o644)]
    entries += [(f"sources/{n}", sources[n], 0o644) for n in sorted(sources)]
    if src.readme:
        entries.append(("documentation/README.md", src.readme.encode(), 0o644))
    warnings: list[str] = []
    binary = _host_binary(sources, c_files, identifier, compiler, warnings)
    if binary is not None:
        entries.append((binary[0], binary[1], 0o755))
    return _zip(entries), warnings


def _host_binary(sources: dict[str, bytes], c_files: tuple[str, ...], identifier: str,
                 compiler: str | None, warnings: list[str]) -> tuple[str, bytes] | None:
    """The host binary's path in the FMU and its bytes, or None with a warning."""
    source_only = "wrote a source FMU without binaries"
    plat = host_platform()
    if plat is None:
        warnings.append(f"FMI 2.0 names no binary folder for this platform; {source_only}")
        return None
    if compiler == "":
        warnings.append(f"no host binary requested; {source_only}")
        return None
    cmd, given = find_compiler(compiler)
    if cmd is None:
        warnings.append(f"no C compiler found (looked for {given!r}; set CC); {source_only}")
        return None
    include, _origin = fmi2_headers()
    folder, suffix = plat
    with tempfile.TemporaryDirectory(prefix="rptcal-fmu-") as tmp:
        sdir = Path(tmp) / "sources"
        sdir.mkdir()
        for n, data in sources.items():
            (sdir / n).write_bytes(data)
        lib = Path(tmp) / "binaries" / folder / f"{identifier}{suffix}"
        try:
            build_shared_library(cmd, sdir, c_files, include, lib)
        except BuildError as exc:
            warnings.append(f"the host binary could not be built ({exc}); {source_only}")
            return None
        return f"binaries/{folder}/{identifier}{suffix}", lib.read_bytes()


def write_fmu(bundle, out: str | Path, *, force: bool = False,
              modes: Sequence[str] = MODES_ALL, options=None, mode: str | None = None,
              fallhead: float = 5.0, compiler: str | None = None) -> tuple[Path, list[str]]:
    """Write the FMI 2.0 co-simulation FMU of a bundle's emulator (``--format fmu``).

    Parameters
    ----------
    bundle : path or rptcal.bundle.Bundle
        The parameter bundle (its C step comes from :func:`rptcal.codegen.c_export.c_sources`,
        which says what a bundle lacks).
    out : path
        The ``.fmu`` file; refused if it exists unless ``force``.
    force : bool
        Overwrite an existing file.
    modes : sequence of {"pump", "turbine"}
        The modes in the FMU (default both, as ``--format c``).
    options : rptcal.runtime.options.EmulatorOptions, optional
        Runtime options of the step (default ``EmulatorOptions()``, those of the Python step
        API); ``options.dt`` is the FMU's sample time.
    mode : {"pump", "turbine"}, optional
        Start value of the ``mode`` parameter (default the first of ``modes``).
    fallhead : float
        Start value of the ``fallhead`` parameter [m].
    compiler : str, optional
        C compiler command for the host binary (default ``$CC``, else ``cc``; ``""``: none).

    Returns
    -------
    (Path, list of str)
        The FMU written and the warnings, each already printed as one ``warning:`` line (e.g.
        no compiler: a source FMU without binaries).

    Raises
    ------
    InputError
        ``out`` does not end in ``.fmu`` or exists without ``force``; ``mode`` or ``fallhead``
        are not valid.
    BundleError
        The bundle lacks what the step needs (from the C exporter).
    """
    out = Path(out)
    if out.suffix.lower() != FMU_SUFFIX:
        raise InputError(f"{out}: an FMU file must end in {FMU_SUFFIX}")
    modes = tuple(modes)
    if mode is not None and mode not in modes:
        raise InputError(f"mode = {mode!r}: expected one of the exported modes "
                         f"({', '.join(modes) or 'none'})")
    if isinstance(fallhead, bool) or not (isinstance(fallhead, int | float)
                                          and math.isfinite(fallhead) and fallhead >= 0.0):
        raise InputError(f"fallhead = {fallhead!r}: must be a finite number ≥ 0 m")
    ensure_can_write(out, force)
    src = c_step(bundle, options=options, modes=modes)
    data, warnings = fmu_bytes(src, mode=mode, fallhead=float(fallhead), compiler=compiler)
    atomic_write_bytes(out, data, force=force)
    warnings = [f"{out}: {w}" for w in warnings]
    for w in warnings:
        warn(w)
    return out, warnings
