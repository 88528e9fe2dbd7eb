"""The closed-loop models' parameters: the emulator rig, the hydraulic setup, the speed controllers.

:class:`EmulatorRig` (the plant the emulator drives: inertias, friction, the drives' error maps and
lags, the torque sensors, cogging; from a bundle with :meth:`EmulatorRig.from_bundle`, from a plant
file with :func:`rptcal.runtime.plant_file.load_plant`), :class:`HydraulicSetup` (the reference's
drivetrains, eq. 7, 10), :class:`SpeedController` (the AF-PMSMs' PI speed control of both setups)
and :class:`Cogging`. The models they parametrise are described in :mod:`rptcal.runtime.plant`
(the kernels); :func:`rptcal.runtime.plant_layout.pack_plant` and
:func:`~rptcal.runtime.plant_layout.pack_reference` put them into a closed-loop buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rptcal.dtc import DTCErrorMap
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable, LinearFriction
from rptcal.interp import interp_linear

__all__ = ["SpeedController", "Cogging", "EmulatorRig", "HydraulicSetup"]


@dataclass(frozen=True)
class SpeedController:
    """An AF-PMSM in speed control: PI with clamping anti-windup and a torque limit.

    Parameters
    ----------
    kp : float
        Proportional gain, ≥ 0 [N·m·s/rad].
    ki : float
        Integral gain, ≥ 0 [N·m/rad].
    torque_max : float
        |τ_m| limit, > 0 [N·m].
    """

    kp: float
    ki: float
    torque_max: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"speed controller: {name} = {v!r} must be a finite number ≥ 0")
        if not (math.isfinite(self.torque_max) and self.torque_max > 0.0):
            raise InputError(f"speed controller: torque_max = {self.torque_max!r} must be > 0 N·m")


def _filled_error_map(node, where: str) -> DTCErrorMap:
    """The bundle's measured error map with unmeasured (NaN) cells filled along the torque axis.

    Each speed column is linearly inter- and extrapolated over its measured setpoints (columns
    with fewer than two take the nearest column that has them).
    """
    d = node.datasets
    omega = np.asarray(d["omega_meas"], dtype=float)
    tau = np.asarray(d["tau_set_meas"], dtype=float)
    err = np.array(d["error"], dtype=float)
    good = [j for j in range(omega.size) if np.isfinite(err[:, j]).sum() >= 2]
    if not good:
        raise BundleError(f"{where}: the DTC error map has no speed with two measured setpoints")
    filled = np.empty_like(err)
    for j in range(omega.size):
        src = j if j in good else min(good, key=lambda g: abs(omega[g] - omega[j]))
        col = err[:, src]
        fin = np.isfinite(col)
        filled[:, j] = interp_linear(tau, tau[fin], col[fin])
    return DTCErrorMap(omega, tau, filled)


@dataclass(frozen=True)
class Cogging:
    """Cogging torque of an AF-PMSM, ``A·sin(N·θ + φ)``, positive when braking.

    Parameters
    ----------
    amplitude : float
        A, ≥ 0 [N·m].
    periods_per_rev : float
        N, ≥ 0 [-].
    phase : float
        φ [rad].
    """

    amplitude: float = 0.0
    periods_per_rev: float = 0.0
    phase: float = 0.0


@dataclass(frozen=True)
class EmulatorRig:
    """The emulator-rig plant (the model: :mod:`rptcal.runtime.plant`).

    Parameters
    ----------
    J_b : (float, float)
        Drivetrain inertia [kg·m²].
    friction_pmsm : (FrictionTable, FrictionTable)
        Friction beyond the torque sensor (the AF-PMSM) [N·m] over ω [rad/s].
    error_map : (DTCErrorMap or None, DTCErrorMap or None)
        The drive's torque error: with ``error_reference = "sensor"`` the measured
        ε(τ̂, ω) = τ − τ̂ at the sensor (the bundle's map, which includes the IM friction); with
        ``"airgap"`` the true estimator error e(τ̂, ω) = τ_air − τ̂ of the air-gap torque.
    friction_im : (FrictionTable or None, FrictionTable or None)
        IM friction: subtracted from the air-gap torque with ``"airgap"``; with ``"sensor"``
        used only without an error map (then τ = τ̂ − τ_f,IM).
    drive_lag : float
        Time constant of the drives' torque response, ≥ 0 [s] (``drive_lags`` overrides it per
        drive).
    J_im : (float or None, float or None)
        Inertia on the IM side of the torque sensor (None: unknown; the sensor then reads the
        lagged drive torque) [kg·m²].
    error_reference : {"sensor", "airgap"}
        What ``error_map`` is relative to (see above).
    cogging : (Cogging, Cogging)
        Cogging of each AF-PMSM.
    pmsm_lag : float
        Torque (current-loop) lag of the AF-PMSM drives, both setups, ≥ 0 [s].
    shaft_noise : float
        Standard deviation of the torque sensors' white noise, ≥ 0 [N·m].
    shaft_offset : (float, float)
        Zero offsets of the torque sensors [N·m].
    drive_lags : (float or None, float or None)
        Per-drive torque lag (None: ``drive_lag``) [s].
    encoder_ppr : int or None
        Encoder pulses per revolution of both setups' AF-PMSMs (None: the scenario's
        ``plant.encoder_ppr``).
    hydraulic : HydraulicSetup or None
        The true hydraulic setup, the reference the emulation must follow (None: the bundle's
        J_a, τ_fa).
    source : str
        Where the plant came from (``"bundle"`` or the plant file), for the output.
    seed : int
        Seed of the sensor-noise generator.
    """

    J_b: tuple[float, float]
    friction_pmsm: tuple[FrictionTable, FrictionTable]
    error_map: tuple[DTCErrorMap | None, DTCErrorMap | None] = (None, None)
    friction_im: tuple[FrictionTable | None, FrictionTable | None] = (None, None)
    drive_lag: float = 3e-3
    J_im: tuple[float | None, float | None] = (None, None)
    error_reference: str = "sensor"
    cogging: tuple[Cogging, Cogging] = (Cogging(), Cogging())
    pmsm_lag: float = 0.0
    shaft_noise: float = 0.0
    shaft_offset: tuple[float, float] = (0.0, 0.0)
    drive_lags: tuple[float | None, float | None] = (None, None)
    encoder_ppr: int | None = None
    hydraulic: HydraulicSetup | None = None
    source: str = "bundle"
    seed: int = 0

    def __post_init__(self) -> None:
        for i, j in enumerate(self.J_b):
            if not (math.isfinite(j) and j > 0.0):
                raise InputError(f"emulator rig: J_b of runner{i + 1} = {j!r} must be > 0 kg·m²")
        for i, j in enumerate(self.J_im):
            if j is not None and not (math.isfinite(j) and 0.0 < j < self.J_b[i]):
                raise InputError(f"emulator rig: J_im of runner{i + 1} = {j!r} must be in "
                                 f"(0, J_b = {self.J_b[i]:g}) kg·m²")
        for name, v in (("drive_lag", self.drive_lag), ("pmsm_lag", self.pmsm_lag),
                        ("shaft_noise", self.shaft_noise)):
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"emulator rig: {name} = {v!r} must be a finite number ≥ 0")
        for i, v in enumerate(self.drive_lags):
            if v is not None and not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"emulator rig: drive_lag of runner{i + 1} = {v!r} must be ≥ 0 s")
        if self.error_reference not in ("sensor", "airgap"):
            raise InputError(f"emulator rig: error_reference = {self.error_reference!r}, "
                             "expected 'sensor' or 'airgap'")

    def lag(self, index: int) -> float:
        """The torque lag of drive ``index`` (0 or 1) [s]."""
        v = self.drive_lags[index]
        return float(self.drive_lag if v is None else v)

    @classmethod
    def from_bundle(cls, bundle, drive_lag: float = 3e-3) -> EmulatorRig:
        """The plant from a bundle: J_b, the AF-PMSM (and IM) friction, the measured error map.

        A plant made of the bundle under test hides every calibration error (the emulator's
        corrections cancel its own parameters by construction); ``rptcal emulate --plant``
        (:mod:`rptcal.runtime.plant_file`) gives an independent one.

        Parameters
        ----------
        bundle : rptcal.bundle.Bundle
            A loaded bundle.
        drive_lag : float
            Drive torque lag [s] (the bundle's identified lag, ``/dtc/runner{i}`` attribute
            ``drive_lag``, is used where present).

        Raises
        ------
        BundleError
            A group the plant needs is missing (named in the message).
        """
        from rptcal.bundle.layout import friction_group, inertia_group

        where = str(bundle.path)
        J, fp, em, fi, lags, jim = [], [], [], [], [], []
        for i in (1, 2):
            gj = bundle.inertia["emulator"].get(i)
            if gj is None or "J" not in gj.attrs:
                raise BundleError(f"{where}: no {inertia_group('emulator', i)} attribute 'J' (the "
                                  "plant needs J_b)")
            J.append(float(gj.attrs["J"]))
            gf = bundle.friction["emulator"].get(i)
            if gf is None:
                raise BundleError(f"{where}: no group {friction_group('emulator', i)} (the plant "
                                  "needs the AF-PMSM friction)")
            if gf.has_table("pmsm"):
                fp.append(gf.table("pmsm"))
            elif gf.eq9 == "pmsm" and "omega_fb" in gf.datasets:
                fp.append(gf.table("fb"))
            else:
                raise BundleError(f"{where}: {gf.path} has no 'omega_pmsm', 'tau_pmsm' (the plant "
                                  "needs the AF-PMSM friction table)")
            fi.append(gf.table("im") if gf.has_table("im") else None)
            j_im = gf.attrs.get("J_im")
            jim.append(float(j_im) if j_im is not None and 0.0 < float(j_im) < J[-1] else None)
            gd = bundle.dtc.get(i)
            lag = None
            if gd is not None and "error" in gd.datasets:
                em.append(_filled_error_map(gd.node, f"{where}: {gd.path}"))
                value = gd.attrs.get("drive_lag")
                lag = float(value) if value is not None and math.isfinite(float(value)) else None
            else:
                em.append(None)
            lags.append(lag)
        return cls(J_b=tuple(J), friction_pmsm=tuple(fp), error_map=tuple(em),
                   friction_im=tuple(fi), drive_lag=float(drive_lag), drive_lags=tuple(lags),
                   J_im=tuple(jim), source="bundle")


@dataclass(frozen=True)
class HydraulicSetup:
    """The hydraulic-setup reference model's drivetrains (eq. 7, 10).

    Parameters
    ----------
    J_a : (float, float)
        Inertia [kg·m²].
    friction_a : (LinearFriction, LinearFriction)
        τ_fa, eq. (10).
    """

    J_a: tuple[float, float]
    friction_a: tuple[LinearFriction, LinearFriction]
