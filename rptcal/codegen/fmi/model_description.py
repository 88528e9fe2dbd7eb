"""``modelDescription.xml`` of the emulator's FMI 2.0 co-simulation FMU.

The description is written from the variable table of :mod:`rptcal.codegen.fmi.variables` (the
one the C wrapper is generated from): units in ``<UnitDefinitions>``, the mode as an enumeration
type, the log categories, ``<DefaultExperiment>`` with the emulator's sample time as the step
size, the variables with causality, variability and start values, and ``<ModelStructure>`` (the
outputs change only in ``fmi2DoStep``: no direct dependency on the inputs of the same
communication point). The bundle the FMU was made from is named in ``description``, in the
constant ``bundle_sha256`` and in a ``<VendorAnnotations>`` entry of the tool ``rptcal``.
"""

from __future__ import annotations

import hashlib
import math
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass

from rptcal.codegen.fmi.variables import LOG_CATEGORIES, MODES, Variable

__all__ = ["UNITS", "FmuInfo", "model_description", "guid_for"]

#: Units of the FMU's variables: name → (SI base-unit exponents, display units {name: factor}).
#: A display value is ``factor × value`` (FMI 2.0 §2.2.2).
UNITS = {
    "rad/s": ({"rad": 1, "s": -1}, {"rpm": 30.0 / math.pi}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {"kN.m": 1e-3}),
    "m": ({"m": 1}, {}),
    "m3/s": ({"m": 3, "s": -1}, {"l/s": 1e3}),
    "1": ({}, {}),
}

_MODE_DESCRIPTIONS = {"pump": "pump mode (RPTCAL_PUMP)", "turbine": "turbine mode (RPTCAL_TURBINE)"}


@dataclass(frozen=True)
class FmuInfo:
    """What the modelDescription says about the FMU beyond its variables.

    Parameters
    ----------
    model_identifier : str
        modelIdentifier (a C identifier; the name of the shared library).
    model_name : str
        modelName.
    bundle_name, bundle_version : str
        The bundle's ``name`` and ``version``.
    content_sha256 : str
        The bundle's ``content_sha256``.
    dt : float
        The emulator's sample time, ``<DefaultExperiment stepSize>`` [s].
    generation_tool : str
        ``generationTool`` (``rptcal X.Y.Z``).
    source_files : tuple of str
        The C files (paths under ``sources/``) an importer compiles.
    """

    model_identifier: str
    model_name: str
    bundle_name: str
    bundle_version: str
    content_sha256: str
    dt: float
    generation_tool: str
    source_files: tuple[str, ...]


def _fmt(x: float | int | bool | str) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    return str(x)


def _sub(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
    return ET.SubElement(parent, tag, {k: _fmt(v) for k, v in attrs.items() if v is not None})


def _variable(parent: ET.Element, v: Variable) -> None:
    sv = _sub(parent, "ScalarVariable", name=v.name, valueReference=v.vr,
              description=v.description or None, causality=v.causality,
              variability=v.variability, initial=v.initial)
    attrs: dict[str, object] = {}
    if v.type == "Enumeration":
        attrs["declaredType"] = "Mode"
    if v.unit is not None:
        attrs["unit"] = v.unit
    attrs["start"] = v.start
    _sub(sv, v.type, **attrs)


def model_description(vs: Iterable[Variable], info: FmuInfo, guid: str) -> str:
    """The text of ``modelDescription.xml`` (FMI 2.0, co-simulation).

    Parameters
    ----------
    vs : iterable of Variable
        The variables (:func:`rptcal.codegen.fmi.variables.variables`), in their order.
    info : FmuInfo
        Identifier, bundle, sample time and source files.
    guid : str
        The GUID (:func:`guid_for`).

    Returns
    -------
    str
        UTF-8 XML text with its declaration.
    """
    vs = tuple(vs)
    root = ET.Element("fmiModelDescription")
    for k, v in (("fmiVersion", "2.0"), ("modelName", info.model_name), ("guid", guid),
                 ("description", f"rptcal emulator of the CR RPT (paper §2, SPEC §6) with bundle "
                                 f"{info.bundle_name} v{info.bundle_version}, content_sha256 "
                                 f"{info.content_sha256}"),
                 ("version", str(info.bundle_version)), ("generationTool", info.generation_tool),
                 ("variableNamingConvention", "flat"), ("numberOfEventIndicators", "0")):
        root.set(k, v)
    cs = _sub(root, "CoSimulation", modelIdentifier=info.model_identifier,
              needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
              canInterpolateInputs=False, maxOutputDerivativeOrder=0,
              canRunAsynchronuously=False, canBeInstantiatedOnlyOncePerProcess=False,
              canNotUseMemoryManagementFunctions=False, canGetAndSetFMUstate=False,
              canSerializeFMUstate=False, providesDirectionalDerivative=False)
    files = _sub(cs, "SourceFiles")
    for name in info.source_files:
        _sub(files, "File", name=name)
    units = _sub(root, "UnitDefinitions")
    used = {v.unit for v in vs if v.unit is not None}
    for name, (base, display) in UNITS.items():
        if name not in used:
            continue
        u = _sub(units, "Unit", name=name)
        _sub(u, "BaseUnit", **base)
        for dname, factor in display.items():
            _sub(u, "DisplayUnit", name=dname, factor=float(factor))
    types = _sub(root, "TypeDefinitions")
    enum = _sub(_sub(types, "SimpleType", name="Mode", description="operating mode of the RPT"),
                "Enumeration")
    for name, value in MODES.items():
        _sub(enum, "Item", name=name, value=value, description=_MODE_DESCRIPTIONS[name])
    cats = _sub(root, "LogCategories")
    for name, description in LOG_CATEGORIES.items():
        _sub(cats, "Category", name=name, description=description)
    _sub(root, "DefaultExperiment", startTime=0.0, stepSize=float(info.dt))
    tool = _sub(_sub(root, "VendorAnnotations"), "Tool", name="rptcal")
    _sub(tool, "Bundle", name=info.bundle_name, version=str(info.bundle_version),
         content_sha256=info.content_sha256, dt=float(info.dt))
    mv = _sub(root, "ModelVariables")
    for v in vs:
        _variable(mv, v)
    ms = _sub(root, "ModelStructure")
    outputs = _sub(ms, "Outputs")
    for i, v in enumerate(vs, start=1):
        if v.causality == "output":
            # the outputs are those of the last sample taken in fmi2DoStep: no direct
            # feedthrough from the inputs set at the same communication point
            _sub(outputs, "Unknown", index=i, dependencies="")
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def guid_for(parts: Iterable[bytes]) -> str:
    """A GUID that changes with any of ``parts`` (the FMU's sources and its description).

    Parameters
    ----------
    parts : iterable of bytes
        The content that identifies the FMU (hashed in order).

    Returns
    -------
    str
        ``{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}``.
    """
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"
