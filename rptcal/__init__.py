"""rptcal: calibration toolkit and emulator runtime for HIL emulators of CR pump-turbines."""

from __future__ import annotations

from rptcal.errors import (
    BundleError,
    ComputationError,
    ConfigError,
    InputError,
    OutputExistsError,
    RptcalError,
)

# The Python API: every command is a function with the command's arguments (lazy imports keep
# ``import rptcal`` and ``rptcal --help`` fast). The stage functions take logs as paths or
# DataFrames, ``output`` is optional, and they return result objects (rptcal.commands.results):
# mappings over the ``--json`` summary with ``.to_frame()``, ``.plot()`` and ``.save()``.
_API = {
    "synth": "rptcal.commands.synth",
    "build_tables": "rptcal.commands.build_tables",
    "fit_friction": "rptcal.commands.fit_friction",
    "identify_inertia": "rptcal.commands.identify_inertia",
    "calibrate_dtc": "rptcal.commands.calibrate_dtc",
    "bundle_build": "rptcal.commands.bundle",
    "bundle_inspect": "rptcal.commands.bundle",
    "bundle_validate": "rptcal.commands.bundle",
    "bundle_diff": "rptcal.commands.bundle",
    "bundle_export": "rptcal.commands.bundle",
    "emulate": "rptcal.commands.emulate",
    "report": "rptcal.commands.report",
    "run_pipeline": "rptcal.pipeline.run",
    "load_bundle": ("rptcal.bundle", "load"),
    "Emulator": "rptcal.runtime.emulator",
    "read_table": "rptcal.io.tables",
    "read_log": "rptcal.io.logs",
    "load_rig": "rptcal.rig",
    "FrictionResult": "rptcal.commands.results",
    "InertiaResult": "rptcal.commands.results",
    "DtcResult": "rptcal.commands.results",
    "InspectResult": "rptcal.commands.bundle_results",
    "ValidationResult": "rptcal.commands.bundle_results",
    "DiffResult": "rptcal.commands.bundle_results",
}


def _installed_version() -> str:
    """The installed distribution's version (importlib.metadata is read only when asked: it
    costs some 20 ms, which ``rptcal emulate`` need not pay)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rptcal")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.1.0"


def __getattr__(name: str):
    if name == "__version__":
        value = globals()["__version__"] = _installed_version()
        return value
    target = _API.get(name)
    if target is None:
        raise AttributeError(f"module 'rptcal' has no attribute {name!r}")
    from importlib import import_module

    module, attr = target if isinstance(target, tuple) else (target, name)
    return getattr(import_module(module), attr)


def __dir__() -> list[str]:
    return sorted({*globals(), *_API, "__version__"})


__all__ = [
    *_API,
    "__version__",
    "RptcalError",
    "InputError",
    "ConfigError",
    "OutputExistsError",
    "ComputationError",
    "BundleError",
]
