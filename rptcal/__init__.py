"""rptcal: calibration toolkit and emulator runtime for HIL emulators of CR pump-turbines."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rptcal")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"

from rptcal.errors import (  # noqa: E402
    BundleError,
    ComputationError,
    ConfigError,
    InputError,
    OutputExistsError,
    RptcalError,
)

__all__ = [
    "__version__",
    "RptcalError",
    "InputError",
    "ConfigError",
    "OutputExistsError",
    "ComputationError",
    "BundleError",
]
