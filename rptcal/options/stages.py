"""The options of each stage command, one frozen dataclass each, validated once on creation.

========================  ============================  ==============================
dataclass                 command                       project section
========================  ============================  ==============================
:class:`BuildTables`      ``rptcal build-tables``       ``[tables]``
:class:`FitFriction`      ``rptcal fit-friction``       ``[friction.<setup>]``
:class:`IdentifyInertia`  ``rptcal identify-inertia``   ``[inertia.<setup>]``
:class:`CalibrateDtc`     ``rptcal calibrate-dtc``      ``[dtc]``
:class:`Emulate`          ``rptcal emulate``            ``[emulate]``
========================  ============================  ==============================

The inputs and outputs of a command (logs, ``-o``, ``--plot``, ``--json``, ``--force``) are not
options: the command line declares them (:mod:`rptcal.cli.stages`), the project names the inputs
in its own keys (:mod:`rptcal.pipeline.project`). Every field carries its flag, type, default,
unit, help and check (:func:`rptcal.options.spec.option`); creating an instance checks every
field (:func:`rptcal.options.spec.validate`) and raises :class:`rptcal.errors.InputError` with
today's one-line message naming the option. The stage functions
(:mod:`rptcal.commands`) take the fields as keyword arguments (:func:`rptcal.options.spec.values`)
and create the dataclass themselves, so the Python API is checked the same way.

Only the standard library (``rptcal --help`` builds its options from here).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any

from rptcal.conventions import REFERENCES, SETUPS
from rptcal.errors import InputError
from rptcal.options.spec import option, validate

__all__ = ["BuildTables", "FitFriction", "IdentifyInertia", "CalibrateDtc", "Emulate",
           "ROBUST_LOSSES", "DEFAULT_ZETA_TOL", "DEFAULT_SETTLE", "DEFAULT_OMEGA_END",
           "parse_offset"]

#: ζ tolerance of one ζ line [-] (:mod:`rptcal.tables.lines` has the same default).
DEFAULT_ZETA_TOL = 0.005
#: Transient dropped after each step [s] (:data:`rptcal.plateaus.steps.DEFAULT_SETTLE`).
DEFAULT_SETTLE = 0.5
#: Clustering tolerances of the DTC map: held speeds [rad/s], setpoints [N·m]
#: (:mod:`rptcal.plateaus.steps`).
DEFAULT_OMEGA_TOL, DEFAULT_TAU_TOL = 2.0, 0.5
#: End speed ω(T) of a coast-down per setup: standstill, or 35 rad/s above the AF-PMSM cogging
#: [rad/s].
DEFAULT_OMEGA_END = {"hydraulic": 0.0, "emulator": 35.0}
#: Losses of the eq. (10) fit (:data:`rptcal.friction.fit.ROBUST_LOSSES`); ``linear``: ordinary
#: least squares.
ROBUST_LOSSES = ("linear", "soft_l1", "huber", "cauchy")


# --- the checks (each returns today's one-line message, or None) --------------------------------

def _one_of(value: str, choices: tuple[str, ...]) -> str:
    """The command line's parse-time check of a choice (a usage error, exit code 2)."""
    import typer

    if value is not None and value not in choices:
        raise typer.BadParameter(f"{value!r} is not one of {', '.join(map(repr, choices))}")
    return value


def _setup_arg(value: str) -> str:
    return _one_of(value, SETUPS)


def _components_arg(value: list[str] | None) -> list[str] | None:
    for v in value or []:
        _one_of(v, ("im", "pmsm"))
    return value


def _robust_arg(value: str | None) -> str | None:
    import typer

    if value is not None and value not in ROBUST_LOSSES:
        raise typer.BadParameter(f"{value!r} is not one of 'soft_l1', 'huber', 'cauchy'")
    return value


def _reference_arg(value: str) -> str:
    return _one_of(value, REFERENCES)


def _setup(value: str) -> str | None:
    if value not in SETUPS:
        return f"--setup '{value}': expected 'hydraulic' or 'emulator'"
    return None


def _positive(flag: str):
    def check(v: Any) -> str | None:
        if v is None:
            return None
        if not (isinstance(v, (int, float)) and v > 0.0 and math.isfinite(v)):
            return f"{flag} must be a positive number, got {v!r}"
        return None
    return check


def _at_least_zero(flag: str):
    def check(v: float) -> str | None:
        if not (math.isfinite(v) and v >= 0.0):
            return f"{flag} {v}: expected a number >= 0"
        return None
    return check


def _loss(robust: str | None) -> str:
    return "linear" if robust in (None, "", "linear") else str(robust)


def _robust(v: str | None) -> str | None:
    if _loss(v) not in ROBUST_LOSSES:
        return (f"--robust '{v}': expected one of "
                f"{', '.join(x for x in ROBUST_LOSSES if x != 'linear')}")
    return None


def _f_scale(v: float | None) -> str | None:
    if v is not None and not (math.isfinite(v) and v > 0.0):
        return f"--f-scale {v}: expected a positive number [N·m]"
    return None


def parse_offset(value) -> str | float:
    """``--offset``: ``"auto"``, ``"none"`` or a torque [N·m] (InputError otherwise)."""
    if value is None:
        return "auto"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = float(value)
    else:
        text = str(value).strip().lower()
        if text in ("auto", "none"):
            return text
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"--offset '{value}': expected auto, none or a torque [N·m]"
                             ) from None
    if not math.isfinite(v):
        raise InputError(f"--offset '{value}': expected a finite torque [N·m]")
    return v


def _offset(v) -> None:
    parse_offset(v)         # raises with its own message


def _omega_end(v: float | None) -> str | None:
    if v is not None and not (math.isfinite(float(v)) and float(v) >= 0.0):
        return f"--omega-end {v}: expected a speed >= 0 [rad/s]"
    return None


def _reference(v: str) -> str | None:
    return None if v in REFERENCES else f"--reference {v!r}: expected shaft or airgap"


def _settle_dtc(v: float) -> str | None:
    if not (math.isfinite(v) and v >= 0.0):
        return f"--settle {v!r}: must be a finite time >= 0 s"
    return None


# --- fields shared by several commands ----------------------------------------------------------

def _channels(what: str = "the logger's names") -> Any:
    return option(None, flags=("--channels",), annotation=Path | None, kind="path",
                  help=f"Channel map (TOML) from {what} to canonical names.", show_default=False)


def _rate() -> Any:
    return option(None, flags=("--rate",), annotation=float | None, kind="real", unit="Hz",
                  help="MDF logs (.mf4, .mdf): resample every channel onto a uniform time base "
                  "of this rate [Hz] [default: the fastest channel's time stamps].",
                  show_default=False)


def _setup_field() -> Any:
    return option(MISSING, flags=("--setup",), annotation=str, kind="choice",
                  choices=SETUPS, metavar="hydraulic|emulator", callback=_setup_arg,
                  help="Test setup of the logs.", show_default=False, check=_setup,
                  project=False)   # the project's section names the setup


class _Checked:
    """Validate on creation (:func:`rptcal.options.spec.validate`, then :meth:`_relations`)."""

    def __post_init__(self) -> None:
        self._normalise()
        validate(self)
        self._relations()

    def _normalise(self) -> None:
        """Give empty values their canonical form (as the command line always did)."""

    def _relations(self) -> None:
        """Checks that involve two options."""


# --- the stage commands -------------------------------------------------------------------------

@dataclass(frozen=True)
class BuildTables(_Checked):
    """Options of ``rptcal build-tables`` (paper eq. 1-3, Fig. 4)."""

    zeta_tol: float = option(DEFAULT_ZETA_TOL, flags=("--zeta-tol",), annotation=float,
                             kind="real", help="Tolerance on zeta within one zeta line.",
                             check=_positive("--zeta-tol"))
    zeta_step: float | None = option(
        None, flags=("--zeta-step",), annotation=float | None, kind="real",
        help="Zeta step of the lines when a scattered set is resampled [default: the data "
        "spacing (zeta range)/sqrt(N), rounded down to 1, 2, 2.5, 5 x 10^k].",
        show_default=False, check=_positive("--zeta-step"))
    channels: Path | None = _channels("the file's column names")
    strict: bool = option(False, flags=("--strict",), annotation=bool, kind="bool",
                          help="Reject duplicated operating points instead of averaging them.")
    four_quadrant: bool = option(
        False, flags=("--four-quadrant",), annotation=bool, kind="bool",
        help="Also write four-quadrant tables WH, WB over (x, psi) when the set has no "
        "four-quadrant runs (from the C_h/eta tables of both modes and an extension); with "
        "four-quadrant runs they are always written.")


@dataclass(frozen=True)
class FitFriction(_Checked):
    """Options of ``rptcal fit-friction`` (paper eq. 10, Table 2, Fig. 6)."""

    setup: str = _setup_field()
    robust: str | None = option(
        None, flags=("--robust",), annotation=str | None, kind="robust",
        callback=_robust_arg, metavar="soft_l1|huber|cauchy",
        help="Robust loss of the eq. 10 fit [default: ordinary least squares].",
        show_default=False, check=_robust)
    f_scale: float | None = option(
        None, flags=("--f-scale",), annotation=float | None, kind="real", unit="N·m",
        help="Residual where the robust loss turns linear [N·m] [default: 2 robust std of the "
        "ordinary residuals].", show_default=False, check=_f_scale)
    settle: float = option(DEFAULT_SETTLE, flags=("--settle",), annotation=float, kind="real",
                           unit="s", help="Time dropped at the start of each plateau [s].",
                           check=_at_least_zero("--settle"))
    min_duration: float = option(1.0, flags=("--min-duration",), annotation=float, kind="real",
                                 unit="s", help="Shortest steady part of a plateau that is used "
                                 "[s].", check=_at_least_zero("--min-duration"))
    omega_min: float = option(1.0, flags=("--omega-min",), annotation=float, kind="real",
                              unit="rad/s", help="Plateaus slower than this are ignored "
                              "(standstill) [rad/s].", check=_at_least_zero("--omega-min"))
    merge_tol: float = option(0.5, flags=("--merge-tol",), annotation=float, kind="real",
                              unit="rad/s", help="Plateau speeds closer than this become one "
                              "table breakpoint [rad/s].", check=_at_least_zero("--merge-tol"),
                              cli=False, project=False)
    offset: str | float = option(
        "auto", flags=("--offset",), annotation=str, kind="offset", unit="N·m",
        metavar="auto|none|VALUE",
        help="Zero offset of the torque sensor: auto (from plateaus in both directions, else "
        "standstill), none, or a value [N·m] (hydraulic); kept out of beta.", check=_offset)
    component: tuple[str, ...] | str | None = option(
        None, flags=("--component",), annotation=list[str] | None, kind="choice",
        callback=_components_arg, metavar="im|pmsm",
        help="Emulator setup: the machine a log characterises; once for all logs or once per "
        "log in order [default: from the file name].", show_default=False,
        project=False)     # the project's im and pmsm keys say it
    offset_from: tuple[Path, ...] = option(
        (), flags=("--offset-from",), annotation=list[Path] | None, kind="paths",
        metavar="LOG", help="Hydraulic setup: also take the sensor's zero from the standstill "
        "stretches of this log (e.g. a coast-down to rest); repeatable.", show_default=False)
    accept_poor_fit: bool = option(False, flags=("--accept-poor-fit",), annotation=bool,
                                   kind="bool", help="Keep a fit that fails the quality gate (a "
                                   "warning instead of an error).")
    channels: Path | None = _channels()
    rate: float | None = _rate()

    def _normalise(self) -> None:
        if not self.offset_from:
            object.__setattr__(self, "offset_from", ())

    def _relations(self) -> None:
        if isinstance(self.offset_mode, float) and self.setup != "hydraulic":
            raise InputError("--offset VALUE applies to --setup hydraulic only (in the emulator "
                             "setup the sensor's offset cancels in the drivetrain sum; use auto "
                             "or none)")
        if self.offset_from and (self.setup != "hydraulic" or self.offset_mode != "auto"):
            raise InputError("--offset-from applies to --setup hydraulic with --offset auto (in "
                             "the emulator setup the sensor's offset cancels in the drivetrain "
                             "sum)")

    @property
    def loss(self) -> str:
        """The loss of the eq. (10) fit (``linear``: ordinary least squares)."""
        return _loss(self.robust)

    @property
    def offset_mode(self) -> str | float:
        """``auto``, ``none`` or the sensor's zero offset [N·m] (:func:`parse_offset`)."""
        return parse_offset(self.offset)


@dataclass(frozen=True)
class IdentifyInertia(_Checked):
    """Options of ``rptcal identify-inertia`` (paper eq. 11, 4.1, Table 2)."""

    setup: str = _setup_field()
    omega_end: float | None = option(
        None, flags=("--omega-end",), annotation=float | None, kind="real", unit="rad/s",
        help="End speed omega(T) [rad/s] [default: standstill for hydraulic, 35 for emulator].",
        show_default=False, check=_omega_end)
    t0: tuple[float, ...] | float | None = option(
        None, flags=("--t0",), annotation=list[float] | None, kind="reals", unit="s",
        help="Start of the free deceleration instead of the detected release [s]; once for all "
        "logs or once per log in order.", show_default=False)
    accept_poor_fit: bool = option(False, flags=("--accept-poor-fit",), annotation=bool,
                                   kind="bool", help="Keep a coast-down whose fit fails the "
                                   "quality gate (a warning instead of an error).")
    channels: Path | None = _channels()
    rate: float | None = _rate()

    def _normalise(self) -> None:
        if self.t0 is not None and not isinstance(self.t0, (int, float)) and not self.t0:
            object.__setattr__(self, "t0", None)

    @property
    def end_speed(self) -> float:
        """ω(T): ``omega_end`` or the setup's default [rad/s]."""
        return DEFAULT_OMEGA_END[self.setup] if self.omega_end is None else float(self.omega_end)


@dataclass(frozen=True)
class CalibrateDtc(_Checked):
    """Options of ``rptcal calibrate-dtc`` (paper 4.2, Fig. 8, 10)."""

    reference: str = option(
        "shaft", flags=("--reference",), annotation=str, kind="choice", choices=REFERENCES,
        callback=_reference_arg, metavar="shaft|airgap",
        help="Desired torque: the sensor (shaft) torque, or the air-gap torque (sensor torque + "
        "IM friction).", check=_reference)
    settle: float = option(DEFAULT_SETTLE, flags=("--settle",), annotation=float, kind="real",
                           unit="s", help="Transient dropped after each setpoint step and each "
                           "speed change [s].", check=_settle_dtc)
    omega_tol: float = option(DEFAULT_OMEGA_TOL, flags=("--omega-tol",), annotation=float,
                              kind="real", unit="rad/s", help="Clustering tolerance of the held "
                              "speeds [rad/s].", cli=False, project=False)
    tau_tol: float = option(DEFAULT_TAU_TOL, flags=("--tau-tol",), annotation=float,
                            kind="real", unit="N·m", help="Clustering tolerance of the setpoints "
                            "[N·m].", cli=False, project=False)
    channels: Path | None = _channels()
    rate: float | None = _rate()


@dataclass(frozen=True)
class Emulate(_Checked):
    """Options of ``rptcal emulate`` (paper Fig. 9, 10)."""

    plant: Path | None = option(
        None, flags=("--plant",), annotation=Path | None, kind="path",
        help="The emulator rig to run against: a plant file (TOML, docs/formats.md) or the "
        "truth.json of rptcal synth; default: the bundle's own parameters.", show_default=False)
