"""Exception hierarchy of rptcal.

Every error a user can cause derives from :class:`RptcalError`; the command line turns it into one
line ``error: …`` on stderr and exit code 1. The subclasses also derive from the matching built-in
exception, so library callers can catch either (``except ValueError`` works for :class:`InputError`).
"""

from __future__ import annotations


class RptcalError(Exception):
    """Base class of every error that rptcal reports to a user."""


class InputError(RptcalError, ValueError):
    """An input file, column, row or value is missing, unreadable or invalid."""


class ConfigError(InputError):
    """A rig file, scenario file, channel map or project file is invalid."""


class OutputExistsError(RptcalError, FileExistsError):
    """The output exists and ``--force`` was not given."""


class ComputationError(RptcalError, RuntimeError):
    """The input was readable but the computation cannot produce a trustworthy result."""


class BundleError(RptcalError, ValueError):
    """A parameter bundle or fragment is invalid, inconsistent or of an unknown schema."""
