"""The emulator's parameters: what it takes from a bundle, as plain parameter objects (SPEC §5, §6).

:class:`EmulatorParams` holds the tables of one mode, the inertias and friction of both setups, the
DTC calibration, the inertia split and the drive lag; :meth:`EmulatorParams.from_bundle` collects
them from a loaded bundle and names any missing or invalid group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rptcal.bundle.layout import (
    StageGroup,
    friction_group,
    inertia_group,
    tables_mode_group,
)
from rptcal.conventions import MODES
from rptcal.dtc import DTCCalibration
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable, LinearFriction

__all__ = ["EmulatorParams"]


@dataclass(frozen=True)
class EmulatorParams:
    """Everything the emulator needs, as plain parameter objects (the bundle's content).

    Parameters
    ----------
    rig : rptcal.rig.Rig
        Machine, conduit and drive limits (SPEC §2).
    mode : {"pump", "turbine"}
        Operating mode.
    fallhead : float
        Level difference Δh between the reservoirs [m].
    tables : rptcal.tables.ModeTables
        C_h, η tables of the mode (``TableSet[mode]``).
    J_a : (float, float)
        Inertia of the hydraulic-setup drivetrains [kg·m²].
    friction_a : (LinearFriction, LinearFriction)
        τ_fa, eq. (10) with the hydraulic setup's α, β.
    J_b : (float, float)
        Inertia of the emulator drivetrains [kg·m²].
    friction_b : (FrictionTable, FrictionTable)
        τ_fb, the friction table eq. (9) uses (consistent with the DTC reference, SPEC §6).
    dtc : (DTCCalibration or None, DTCCalibration or None)
        The DTC calibration of each drive (None: the setpoint is τ_r itself).
    airgap : (bool, bool)
        Whether τ_fb is the whole drivetrain's friction, i.e. the drive torque of eq. (9) is an
        air-gap torque (``eq9_friction = "drivetrain"``); False: τ_fb is the AF-PMSM's and the
        drive torque is the torque at the shaft sensor (``"pmsm"``, a ``shaft`` DTC reference).
    J_im : (float or None, float or None)
        Inertia on the IM side of the torque sensor (None: unknown; the shaft torque is then not
        used by the load observer) [kg·m²].
    friction_im : (FrictionTable or None, FrictionTable or None)
        IM friction, for the shaft-torque measurement with an air-gap drive torque [N·m].
    drive_lag : (float or None, float or None)
        Identified torque lag of each drive (None: unknown, the options' value is used) [s].
    """

    rig: object
    mode: str
    fallhead: float
    tables: object
    J_a: tuple[float, float]
    friction_a: tuple[LinearFriction, LinearFriction]
    J_b: tuple[float, float]
    friction_b: tuple[FrictionTable, FrictionTable]
    dtc: tuple[DTCCalibration | None, DTCCalibration | None] = (None, None)
    airgap: tuple[bool, bool] = (True, True)
    J_im: tuple[float | None, float | None] = (None, None)
    friction_im: tuple[FrictionTable | None, FrictionTable | None] = (None, None)
    drive_lag: tuple[float | None, float | None] = (None, None)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"mode {self.mode!r}: unknown mode, expected 'pump' or 'turbine'")
        if not (math.isfinite(self.fallhead) and self.fallhead >= 0.0):
            raise InputError(f"fallhead = {self.fallhead!r}: must be a finite number ≥ 0 m")
        for name in ("J_a", "J_b"):
            for i, j in enumerate(getattr(self, name)):
                if not (math.isfinite(j) and j > 0.0):
                    raise InputError(f"{name} of runner{i + 1} = {j!r}: must be > 0 kg·m²")
        for i, f in enumerate(self.friction_a):
            if not (f.alpha >= 0.0 and f.beta >= 0.0):
                raise InputError(f"τ_fa of runner{i + 1}: α and β must be ≥ 0")
        for i, (jim, jb) in enumerate(zip(self.J_im, self.J_b, strict=True)):
            if jim is not None and not (math.isfinite(jim) and 0.0 < jim < jb):
                raise InputError(f"J_im of runner{i + 1} = {jim!r}: must be in (0, J_b = "
                                 f"{jb:g}) kg·m²")
        for i, lag in enumerate(self.drive_lag):
            if lag is not None and not (math.isfinite(lag) and 0.0 <= lag <= 1.0):
                raise InputError(f"drive_lag of runner{i + 1} = {lag!r}: must be in [0, 1] s")

    @classmethod
    def from_bundle(cls, bundle, mode: str, fallhead: float) -> EmulatorParams:
        """Collect the parameters from a loaded bundle (SPEC §5).

        Parameters
        ----------
        bundle : rptcal.bundle.Bundle
            A loaded bundle (its typed accessors ``.tables``, ``.inertia``, ``.friction``,
            ``.dtc``, ``.rig`` and ``.path``).
        mode : {"pump", "turbine"}
            Operating mode.
        fallhead : float
            Δh [m].

        Returns
        -------
        EmulatorParams

        Raises
        ------
        BundleError
            A group or item the emulator needs is missing or invalid (the message names it).
        """
        if mode not in MODES:
            raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
        where = str(bundle.path)
        tables = bundle.tables
        if mode not in tables:
            raise BundleError(f"{where}: no {tables_mode_group(mode)} groups (the emulator needs "
                              f"the {mode}-mode C_h, η tables)")
        inertia, friction, dtc_groups = bundle.inertia, bundle.friction, bundle.dtc
        J_a, J_b, fa, fb, dtc = [], [], [], [], []
        airgap, J_im, f_im, lags = [], [], [], []
        for i in (1, 2):
            J_a.append(_attr(where, inertia["hydraulic"].get(i), inertia_group("hydraulic", i),
                             "J", "J_a"))
            J_b.append(_attr(where, inertia["emulator"].get(i), inertia_group("emulator", i),
                             "J", "J_b"))
            ga = friction["hydraulic"].get(i)
            fa.append(LinearFriction(
                _attr(where, ga, friction_group("hydraulic", i), "alpha", "τ_fa"),
                _attr(where, ga, friction_group("hydraulic", i), "beta", "τ_fa")))
            gb = _group(where, friction["emulator"].get(i), friction_group("emulator", i), "τ_fb")
            if not gb.has_table("fb"):
                raise BundleError(f"{where}: {gb.path} has no 'omega_fb', 'tau_fb' "
                                  "(eq. 9's friction term τ_fb is not resolved; rebuild the "
                                  "bundle with the AF-PMSM and IM friction fragments)")
            try:
                fb.append(gb.table("fb"))
            except InputError as exc:
                raise BundleError(f"{where}: {gb.path}: {exc}") from None
            airgap.append(gb.eq9 != "pmsm")
            f_im.append(gb.table("im") if gb.has_table("im") else None)
            J_im.append(_inertia_split(gb, J_b[-1]))
            gd = dtc_groups.get(i)
            if gd is not None:
                try:
                    dtc.append(gd.calibration())
                except InputError as exc:
                    raise BundleError(f"{where}: {gd.path}: {exc}") from None
                lags.append(gd.optional_number("drive_lag"))
            else:
                dtc.append(None)
                lags.append(None)
        J_im = [j if j is not None and 0.0 < j < jb else None for j, jb in zip(J_im, J_b,
                                                                                strict=True)]
        return cls(rig=bundle.rig, mode=mode, fallhead=float(fallhead), tables=tables[mode],
                   J_a=tuple(J_a), friction_a=tuple(fa), J_b=tuple(J_b), friction_b=tuple(fb),
                   dtc=tuple(dtc), airgap=tuple(airgap), J_im=tuple(J_im),
                   friction_im=tuple(f_im), drive_lag=tuple(lags))


def _group(where: str, group: StageGroup | None, path: str, what: str) -> StageGroup:
    """The group, or BundleError naming its ``path`` (from the layout) if absent."""
    if group is None:
        raise BundleError(f"{where}: no group {path} (the emulator needs {what})")
    return group


def _inertia_split(group: StageGroup, J_b: float) -> float | None:
    """The IM side of the drivetrain inertia, J_im, from the machines' step inertias that
    ``fit-friction`` stores (``J_im``, ``J_pmsm``): with both, J_b·J_im/(J_im + J_pmsm) (their
    ratio, so that a common error of the method cancels); with one, J_im or J_b − J_pmsm."""
    j_im = group.optional_number("J_im")
    j_pm = group.optional_number("J_pmsm")
    if j_im is not None and j_pm is not None and j_im > 0.0 and j_pm > 0.0:
        return J_b * j_im / (j_im + j_pm)
    if j_im is not None and 0.0 < j_im < J_b:
        return j_im
    if j_pm is not None and 0.0 < j_pm < J_b:
        return J_b - j_pm
    return None


def _attr(where: str, group: StageGroup | None, path: str, name: str, what: str) -> float:
    node = _group(where, group, path, what)
    if name not in node.attrs:
        raise BundleError(f"{where}: {path} has no attribute '{name}' (the emulator needs "
                          f"{what})")
    try:
        value = float(node.attrs[name])
    except (TypeError, ValueError):
        raise BundleError(f"{where}: {path} attribute '{name}' is not a number") from None
    if not math.isfinite(value):
        raise BundleError(f"{where}: {path} attribute '{name}' is not finite")
    return value
