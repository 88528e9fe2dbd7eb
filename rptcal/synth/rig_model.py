"""The true physics of the synthetic reference rig: friction, inertia and the DTC drive.

The synthetic datasets (``rptcal synth``) are simulated from the parameters held here, so every
calibration stage can be checked against a known answer. The values of
:meth:`ReferenceRig.default` follow the paper (Table 2, §4.1, §4.2, Fig. 6 and 8):

* **Hydraulic setup** (subscript a): per runner a whole-drivetrain inertia ``J_a`` and friction
  exactly of the form of eq. (10), ``τ_fa = α·ω + β·sign(ω)``.
* **Emulator setup** (subscript b): per drivetrain an induction machine (IM) and an AF-PMSM, each with
  its own inertia (they add up to ``J_b``) and a slightly non-linear friction
  ``τ_f(ω) = α·ω + β·sign(ω) + γ·ω·|ω|``; the drivetrain friction is the sum of both. The AF-PMSM
  also has a cogging torque ``A·sin(N·θ + φ)`` (zero mean over a revolution), the reason why the
  emulator coast-downs stop at 35 rad/s (§4.1).
* **DTC drive** of each IM (§4.2): the air-gap torque follows the setpoint ``τ̂`` with a first-order
  lag, and its steady value carries an estimator error ``e(τ̂, ω)``; the torque sensor (between the
  IM and the AF-PMSM) then reads ``τ = τ̂ + e(τ̂, ω) − τ_f,IM(ω)`` at steady speed, so the error of
  Fig. 8 is ``ε_τ = τ − τ̂ = e(τ̂, ω) − τ_f,IM(ω)``.

The machine models live in :mod:`rptcal.synth.machines` (friction, cogging) and
:mod:`rptcal.synth.dtc_drive` (the drive, its estimator error below); this module assembles them
into the drivetrains and the rig and is where their names are imported from.

Sign conventions are those of SPEC §1: friction is positive when it brakes, the drive torques and
the sensor torque positive when they drive the runner.

The estimator error
-------------------
With ``u = τ̂·s/τ_ref`` (``s = tanh(ω/ω_s)`` the direction of rotation, so that reversing the
rotation mirrors the map, ``e(τ̂, −ω) = −e(−τ̂, ω)``), the smooth one-sided parts
``u⁺ = ½(u + √(u² + δ²))`` (motoring) and ``u⁻ = ½(−u + √(u² + δ²))`` (generating), the smooth
ramp ``r(ω) = w·ln(1 + exp((|ω| − ω_k)/w))/Δω`` (zero below the knee ``ω_k = 57.6`` rad/s, linear
above it) and the low-speed shape ``q(ω) = tanh(|ω|/ω_q)``::

    e = s·[ e0 − k_m·u⁺ − k_g·u⁻                      (gain error, larger when generating)
            − r(ω)·(c0 + c_m·u⁺ + c_g·u⁻)             (grows linearly with speed above ω_k)
            + q(ω)·(p0 − p_m·u⁺ − p_g·u⁻) ]           (low-speed setpoint dependence)

At low speed the slope ``∂ε/∂ω`` is positive for small setpoints (``p0 > 0``) and negative for large
generating ones (``p_g > p0``), as in Fig. 8's pump mode. The partial derivative ``∂e/∂τ̂`` is a few
hundredths at most, so the steady torque is strictly increasing in the setpoint
(:meth:`DtcDrive.check_invertible` verifies ``∂τ/∂τ̂ ≥ 0.8`` over the operating range).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rptcal.conventions import SETUPS as _SETUPS
from rptcal.errors import ConfigError, InputError
from rptcal.synth.dtc_drive import DtcDrive
from rptcal.synth.machines import LINEAR_FIT_RANGE, Cogging, MachineFriction

__all__ = [
    "LINEAR_FIT_RANGE",
    "MachineFriction",
    "Cogging",
    "DtcDrive",
    "HydraulicDrivetrain",
    "EmulatorDrivetrain",
    "ReferenceRig",
    "runner_index",
    "true_friction",
    "true_drive_torque",
    "true_dtc_error",
]

_COMPONENTS = ("drivetrain", "im", "pmsm")


def runner_index(runner: int | str) -> int:
    """The 0-based index of a runner given as ``1``, ``2``, ``"1"``, ``"runner1"`` or ``"runner2"``.

    Parameters
    ----------
    runner : int or str
        Runner number (1 upstream in pump mode) or its name.

    Returns
    -------
    int
        0 or 1.
    """
    text = str(runner).strip().lower()
    if text.startswith("runner"):
        text = text[len("runner"):]
    if text not in ("1", "2"):
        raise InputError(f"runner {runner!r}: expected 1, 2, 'runner1' or 'runner2'")
    return int(text) - 1


# --------------------------------------------------------------------------------------------
# drivetrains and the rig
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HydraulicDrivetrain:
    """One runner drivetrain of the hydraulic test setup (subscript a).

    Parameters
    ----------
    inertia : float
        J_a [kg·m²].
    friction : MachineFriction
        τ_fa, eq. (10) (``gamma = 0``).
    """

    inertia: float
    friction: MachineFriction

    def to_dict(self) -> dict:
        """Plain values."""
        return {"inertia": float(self.inertia), "friction": self.friction.to_dict()}

    @classmethod
    def from_dict(cls, d: dict, where: str) -> HydraulicDrivetrain:
        """Inverse of :meth:`to_dict`."""
        _keys(d, ("inertia", "friction"), where)
        return cls(inertia=_number(d["inertia"], f"{where}.inertia"),
                   friction=MachineFriction.from_dict(d["friction"], f"{where}.friction"))


@dataclass(frozen=True)
class EmulatorDrivetrain:
    """One drivetrain of the emulator setup (subscript b): IM + torque sensor + AF-PMSM.

    Parameters
    ----------
    inertia_im, inertia_pmsm : float
        Inertia of the IM side and of the AF-PMSM side of the torque sensor [kg·m²].
    friction_im, friction_pmsm : MachineFriction
        Friction of each machine.
    cogging : Cogging
        Cogging torque of the AF-PMSM.
    drive : DtcDrive
        The DTC drive of the IM.
    """

    inertia_im: float
    inertia_pmsm: float
    friction_im: MachineFriction
    friction_pmsm: MachineFriction
    cogging: Cogging = field(default_factory=Cogging)
    drive: DtcDrive = field(default_factory=DtcDrive)

    @property
    def inertia(self) -> float:
        """J_b, the whole drivetrain [kg·m²]."""
        return float(self.inertia_im + self.inertia_pmsm)

    @property
    def friction(self) -> MachineFriction:
        """τ_fb, the drivetrain friction (sum of both machines)."""
        return self.friction_im + self.friction_pmsm

    def to_dict(self) -> dict:
        """Plain values."""
        return {"inertia_im": float(self.inertia_im), "inertia_pmsm": float(self.inertia_pmsm),
                "friction_im": self.friction_im.to_dict(),
                "friction_pmsm": self.friction_pmsm.to_dict(),
                "cogging": self.cogging.to_dict(), "drive": self.drive.to_dict()}

    @classmethod
    def from_dict(cls, d: dict, where: str) -> EmulatorDrivetrain:
        """Inverse of :meth:`to_dict`."""
        _keys(d, ("inertia_im", "inertia_pmsm", "friction_im", "friction_pmsm", "cogging",
                  "drive"), where)
        return cls(inertia_im=_number(d["inertia_im"], f"{where}.inertia_im"),
                   inertia_pmsm=_number(d["inertia_pmsm"], f"{where}.inertia_pmsm"),
                   friction_im=MachineFriction.from_dict(d["friction_im"], f"{where}.friction_im"),
                   friction_pmsm=MachineFriction.from_dict(d["friction_pmsm"],
                                                           f"{where}.friction_pmsm"),
                   cogging=Cogging.from_dict(d["cogging"], f"{where}.cogging"),
                   drive=DtcDrive.from_dict(d["drive"], f"{where}.drive"))


def _keys(d: Any, names: tuple[str, ...], where: str) -> None:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a table, got {type(d).__name__}")
    unknown = sorted(set(d) - set(names))
    missing = [n for n in names if n not in d]
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}")
    if missing:
        raise ConfigError(f"{where}: missing key(s) {', '.join(missing)}")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ReferenceRig:
    """Every true parameter of the synthetic reference rig.

    Parameters
    ----------
    hydraulic : tuple of HydraulicDrivetrain
        Runner 1 and runner 2 of the hydraulic setup.
    emulator : tuple of EmulatorDrivetrain
        Drivetrain 1 and 2 of the emulator setup.
    pmsm_torque_lag : float
        Time constant of the AF-PMSM drives' torque (current-loop) response, both setups [s].
    stop_width : float
        Width of the smooth ``tanh(ω/w)`` that replaces ``sign(ω)`` in the simulation, so that a
        coast-down comes to rest at ω = 0 without chattering [rad/s].
    """

    hydraulic: tuple[HydraulicDrivetrain, HydraulicDrivetrain]
    emulator: tuple[EmulatorDrivetrain, EmulatorDrivetrain]
    pmsm_torque_lag: float = 1e-3
    stop_width: float = 0.05

    def __post_init__(self) -> None:
        if len(self.hydraulic) != 2 or len(self.emulator) != 2:
            raise ConfigError("ReferenceRig: exactly two drivetrains per setup")
        for setup, trains in (("hydraulic", self.hydraulic), ("emulator", self.emulator)):
            for i, tr in enumerate(trains):
                if not tr.inertia > 0.0:
                    raise ConfigError(f"ReferenceRig: {setup} runner{i + 1} inertia must be > 0")
        for i, tr in enumerate(self.emulator):
            if not (tr.inertia_im > 0.0 and tr.inertia_pmsm > 0.0 and tr.drive.lag > 0.0):
                raise ConfigError(f"ReferenceRig: emulator runner{i + 1}: inertias and drive lag "
                                  "must be > 0")
            tr.drive.check_invertible()
        if not (self.pmsm_torque_lag > 0.0 and self.stop_width > 0.0):
            raise ConfigError("ReferenceRig: 'pmsm_torque_lag' and 'stop_width' must be > 0")

    @classmethod
    def default(cls) -> ReferenceRig:
        """The reference rig of the synthetic datasets (paper Table 2, Fig. 6 and 8).

        The emulator machines' α, β, γ are chosen so that the best linear fit of each drivetrain's
        friction over 10–150 rad/s lies close to Table 2's emulator α, β; the two runners, and the
        IM and AF-PMSM of each, differ.
        """
        hydraulic = (
            HydraulicDrivetrain(inertia=0.51, friction=MachineFriction(2.57e-2, 2.49)),
            HydraulicDrivetrain(inertia=1.08, friction=MachineFriction(3.07e-2, 3.59)),
        )
        emulator = (
            EmulatorDrivetrain(
                inertia_im=0.90, inertia_pmsm=0.56,
                friction_im=MachineFriction(4.5e-3, 1.05, 7.0e-6),
                friction_pmsm=MachineFriction(3.68e-3, 0.867, 5.0e-6),
                cogging=Cogging(amplitude=0.6, periods_per_rev=24.0, phase=0.4),
                drive=DtcDrive(),
            ),
            EmulatorDrivetrain(
                inertia_im=0.88, inertia_pmsm=0.58,
                friction_im=MachineFriction(5.2e-3, 0.98, 6.0e-6),
                friction_pmsm=MachineFriction(3.9e-3, 0.868, 4.0e-6),
                cogging=Cogging(amplitude=0.7, periods_per_rev=24.0, phase=1.9),
                drive=DtcDrive(lag=5e-3, offset=-0.25, gain_motoring=0.35, gain_generating=0.45,
                               speed_offset=0.4, speed_motoring=0.6, speed_generating=0.85,
                               low_offset=0.7, low_motoring=0.25, low_generating=1.3),
            ),
        )
        return cls(hydraulic=hydraulic, emulator=emulator)

    # -- the true functions ------------------------------------------------------------------

    def hydraulic_drivetrain(self, runner: int | str) -> HydraulicDrivetrain:
        """The hydraulic-setup drivetrain of ``runner`` (1, 2, ``"runner1"``, ``"runner2"``)."""
        return self.hydraulic[runner_index(runner)]

    def emulator_drivetrain(self, runner: int | str) -> EmulatorDrivetrain:
        """The emulator-setup drivetrain of ``runner``."""
        return self.emulator[runner_index(runner)]

    def friction_model(self, setup: str, runner: int | str,
                       component: str = "drivetrain") -> MachineFriction:
        """The friction model of a setup's runner drivetrain or machine.

        Parameters
        ----------
        setup : {"hydraulic", "emulator"}
            Test setup.
        runner : int or str
            Runner.
        component : {"drivetrain", "im", "pmsm"}
            What is characterised; the hydraulic setup only has ``"drivetrain"``.
        """
        if setup not in _SETUPS:
            raise InputError(f"setup {setup!r}: expected 'hydraulic' or 'emulator'")
        if component not in _COMPONENTS:
            raise InputError(f"component {component!r}: expected 'drivetrain', 'im' or 'pmsm'")
        if setup == "hydraulic":
            if component != "drivetrain":
                raise InputError(f"component {component!r}: the hydraulic setup has only "
                                 "'drivetrain'")
            return self.hydraulic_drivetrain(runner).friction
        tr = self.emulator_drivetrain(runner)
        return {"drivetrain": tr.friction, "im": tr.friction_im, "pmsm": tr.friction_pmsm}[component]

    def true_friction(self, setup: str, runner: int | str, component: str,
                      omega: np.ndarray | float) -> np.ndarray:
        """True friction torque (exact ``sign(ω)``; cogging, being zero-mean, not included).

        Parameters
        ----------
        setup, runner, component
            The drivetrain or machine, as in :meth:`friction_model`.
        omega : array_like
            Speed [rad/s].

        Returns
        -------
        numpy.ndarray
            τ_f [N·m], positive when braking a positive speed.
        """
        return self.friction_model(setup, runner, component).torque(omega)

    def true_inertia(self, setup: str, runner: int | str, component: str = "drivetrain") -> float:
        """True inertia [kg·m²] of a drivetrain (or, emulator only, of its IM or AF-PMSM side)."""
        if setup == "hydraulic" and component == "drivetrain":
            return float(self.hydraulic_drivetrain(runner).inertia)
        if setup == "emulator" and component in _COMPONENTS:
            tr = self.emulator_drivetrain(runner)
            return {"drivetrain": tr.inertia, "im": float(tr.inertia_im),
                    "pmsm": float(tr.inertia_pmsm)}[component]
        raise InputError(f"no inertia for setup {setup!r}, component {component!r}")

    def true_drive_torque(self, runner: int | str, tau_set: np.ndarray | float,
                          omega: np.ndarray | float) -> np.ndarray:
        """Steady torque-sensor reading of the emulator IM under DTC (Fig. 8's ``τ``).

        ``τ = τ̂ + e(τ̂, ω) − τ_f,IM(ω)`` at constant speed: the air-gap torque minus the IM
        friction between the air gap and the sensor.

        Parameters
        ----------
        runner : int or str
            Runner.
        tau_set : array_like
            Setpoint τ̂ [N·m].
        omega : array_like
            Speed [rad/s].

        Returns
        -------
        numpy.ndarray
            Sensor torque [N·m] (positive driving the runner).
        """
        tr = self.emulator_drivetrain(runner)
        return tr.drive.airgap_torque(tau_set, omega) - tr.friction_im.torque(omega)

    def true_dtc_error(self, runner: int | str, tau_set: np.ndarray | float,
                       omega: np.ndarray | float) -> np.ndarray:
        """Fig. 8's torque error ``ε_τ = τ − τ̂`` at steady speed [N·m]."""
        return self.true_drive_torque(runner, tau_set, omega) - np.asarray(tau_set, dtype=float)

    def emulator_linear_fit(self, runner: int | str) -> tuple[float, float]:
        """Best linear fit ``(α, β)`` of an emulator drivetrain's friction over 10–150 rad/s."""
        return self.emulator_drivetrain(runner).friction.linear_fit(*LINEAR_FIT_RANGE)

    # -- serialisation ------------------------------------------------------------------------

    def to_truth(self) -> dict:
        """Every parameter as plain JSON values (``from_truth`` rebuilds an equal rig)."""
        return {
            "hydraulic": {f"runner{i + 1}": tr.to_dict() for i, tr in enumerate(self.hydraulic)},
            "emulator": {f"runner{i + 1}": tr.to_dict() for i, tr in enumerate(self.emulator)},
            "pmsm_torque_lag": float(self.pmsm_torque_lag),
            "stop_width": float(self.stop_width),
            "models": {
                "friction": "tau_f = alpha*omega + beta*sign(omega) + gamma*omega*|omega| [N*m]",
                "cogging": "tau_cog = amplitude*sin(periods_per_rev*theta + phase) [N*m]",
                "dtc_sensor_torque": "tau = tau_set + e(tau_set, omega) - tau_f_im(omega); "
                                     "e: see rptcal.synth.rig_model (module docstring)",
            },
        }

    @classmethod
    def from_truth(cls, d: dict) -> ReferenceRig:
        """Rebuild the rig from :meth:`to_truth`'s dict, or from a whole ``truth.json`` dict.

        Parameters
        ----------
        d : dict
            ``ReferenceRig.to_truth()`` or the parsed ``truth.json`` (its ``rig_model`` is used).

        Raises
        ------
        ConfigError
            A key is missing, unknown or not a number.
        """
        if isinstance(d, dict) and "rig_model" in d:
            d = d["rig_model"]
        _keys(d, ("hydraulic", "emulator", "pmsm_torque_lag", "stop_width", "models"),
              "truth.rig_model")
        hyd, emu = d["hydraulic"], d["emulator"]
        _keys(hyd, ("runner1", "runner2"), "truth.rig_model.hydraulic")
        _keys(emu, ("runner1", "runner2"), "truth.rig_model.emulator")
        return cls(
            hydraulic=tuple(HydraulicDrivetrain.from_dict(hyd[r], f"truth.rig_model.hydraulic.{r}")
                            for r in ("runner1", "runner2")),
            emulator=tuple(EmulatorDrivetrain.from_dict(emu[r], f"truth.rig_model.emulator.{r}")
                           for r in ("runner1", "runner2")),
            pmsm_torque_lag=_number(d["pmsm_torque_lag"], "truth.rig_model.pmsm_torque_lag"),
            stop_width=_number(d["stop_width"], "truth.rig_model.stop_width"),
        )


def _rig(rig: ReferenceRig | None) -> ReferenceRig:
    return ReferenceRig.default() if rig is None else rig


def true_friction(setup: str, runner: int | str, component: str, omega: np.ndarray | float, *,
                  rig: ReferenceRig | None = None) -> np.ndarray:
    """True friction torque [N·m] of the reference rig (:meth:`ReferenceRig.true_friction`).

    The arguments are those of the method; ``rig`` defaults to :meth:`ReferenceRig.default`.
    """
    return _rig(rig).true_friction(setup, runner, component, omega)


def true_drive_torque(runner: int | str, tau_set: np.ndarray | float, omega: np.ndarray | float,
                      *, rig: ReferenceRig | None = None) -> np.ndarray:
    """Steady DTC sensor torque [N·m] (:meth:`ReferenceRig.true_drive_torque`).

    The arguments are those of the method; ``rig`` defaults to :meth:`ReferenceRig.default`.
    """
    return _rig(rig).true_drive_torque(runner, tau_set, omega)


def true_dtc_error(runner: int | str, tau_set: np.ndarray | float, omega: np.ndarray | float,
                   *, rig: ReferenceRig | None = None) -> np.ndarray:
    """Fig. 8's steady torque error ``τ − τ̂`` [N·m] (:meth:`ReferenceRig.true_dtc_error`)."""
    return _rig(rig).true_dtc_error(runner, tau_set, omega)
