"""The emulator runtime and its step API (SPEC §6; paper §2 Fig. 3, §3.1, §4.1, §4.2).

Every sample (Δt = 1 ms by default) the emulator receives the measured runner speeds ω1, ω2 and
returns the torque setpoints τ̂*1, τ̂*2 for the two drives:

1. safety check of the inputs (finite, |ω| ≤ ``omega_max``), :mod:`rptcal.runtime.safety`;
2. dω/dt of each runner by the causal filter of :mod:`rptcal.runtime.derivative`;
3. the flow rate Q: the rigid water column advanced over the sample with the speeds held, or the
   quasi-static solve (:mod:`rptcal.runtime.conduit`);
4. λ1, λ2, ζ → C_h, η from the bundle's tables → h1, h2 → τ_h1, τ_h2, eq. (1)–(3)
   (:mod:`rptcal.runtime.rpt`); after :meth:`Emulator.release` τ_h = 0;
5. eq. (9): τ_r = τ_h + (J_b − J_a)·dω/dt + (τ_fb − τ_fa) (:mod:`rptcal.runtime.correction`);
6. the DTC calibration τ̂* = cal(τ_r, ω), then the drive limits (|τ̂*| ≤ ``torque_max``,
   |dτ̂*/dt| ≤ ``torque_rate_max``) and the λ watchdog; on a fault the last valid setpoint is held
   and ramped to zero and the fault code is raised.

The step is one kernel (:func:`emulator_step`, compiled by numba when present) on two flat
buffers: the parameters ``P`` and the state ``S``. The same kernel serves the real-time
:meth:`Emulator.step` and the offline closed loop of :mod:`rptcal.runtime.simulate`.

>>> emu = Emulator.from_bundle("build/calib-v0001.h5", "pump", fallhead=5.0)  # doctest: +SKIP
>>> emu.reset(120.0, 114.0)                                                   # doctest: +SKIP
>>> tau1, tau2, state = emu.step(120.0, 114.0)                                # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from rptcal.dtc import DTCCalibration
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable, LinearFriction
from rptcal.hydraulics import MODES
from rptcal.integrator import kernel, kernel_buffer, rk4_kernel
from rptcal.runtime.conduit import (
    C_WATER_INERTIA,
    CON_BASE,
    HYDRAULIC_SIZE,
    pack_hydraulics,
    quasi_static_flow,
    water_column_derivative,
)
from rptcal.runtime.correction import (
    calibrated_setpoint,
    friction_table_torque,
    linear_friction,
    model_following_torque,
    runner_torque,
)
from rptcal.runtime.derivative import filter_coefficient, filtered_derivative
from rptcal.runtime.lookup import Pack, pack_table1d, pack_table2d
from rptcal.runtime.observer import (
    O_CD,
    O_HORIZON,
    O_LAG,
    O_LAGMEAN,
    O_SHAFT_OK,
    design_observer,
    observer_predict,
    observer_update,
    pack_observer_block,
)
from rptcal.runtime.rpt import R_Q_MIN, RPT_BASE, operating_point
from rptcal.runtime.safety import (
    FAULT_LAMBDA,
    FAULT_NONFINITE,
    input_fault,
    limit_setpoint,
    ramp_to_zero,
)

__all__ = [
    "EmulatorParams",
    "EmulatorOptions",
    "EmulatorState",
    "Emulator",
    "EMU_BASE",
    "EMULATOR_SIZE",
    "ES_SIZE",
    "pack_emulator",
    "reset_emulator_state",
    "emulator_step",
    "emulator_step_measured",
    "observer_drive_lag",
    "HAVE_SHAFT1",
    "HAVE_SHAFT2",
    "HAVE_THETA1",
    "HAVE_THETA2",
    "ESTIMATORS",
]

_water_column_step = rk4_kernel(water_column_derivative)

# --- the emulator block of the parameter buffer (after the hydraulic blocks) ----------------------
EMU_BASE = HYDRAULIC_SIZE
E_DT = 0             # Δt [s]
E_JA1 = 1            # J_a, runner 1 and 2 [kg·m²]
E_JA2 = 2
E_JB1 = 3            # J_b [kg·m²]
E_JB2 = 4
E_ALPHA1 = 5         # τ_fa = eq. (10): α [N·m·s], β [N·m]
E_BETA1 = 6
E_ALPHA2 = 7
E_BETA2 = 8
E_FB1 = 9            # offsets of the τ_fb tables
E_FB2 = 10
E_DTC1 = 11          # offsets of the DTC calibration tables (−1: none)
E_DTC2 = 12
E_FILTER_A = 13      # pole of the dω/dt filter sections [-]
E_TORQUE_MAX = 14    # [N·m]
E_STEP_MAX = 15      # torque_rate_max·Δt [N·m]
E_OMEGA_MAX = 16     # [rad/s]
E_LAMBDA_STEPS = 17  # samples outside the stability limits allowed before a trip
E_RAMP_STEP = 18     # fault ramp per step [N·m]
E_ESTIMATOR = 19     # 0: filtered dω/dt (eq. 9 as printed), 1: load observer (model following)
E_OBS1 = 20          # offsets of the load-observer blocks (rptcal.runtime.observer)
E_OBS2 = 21
E_FI1 = 22           # offsets of the IM friction tables (−1: none), for the shaft measurement
E_FI2 = 23
E_AIRGAP1 = 24       # 1: the drive torque τ_d is an air-gap torque (τ_fb is the whole drivetrain)
E_AIRGAP2 = 25
EMU_SIZE = 32
#: Fixed size of an emulator parameter buffer (hydraulic blocks + emulator block).
EMULATOR_SIZE = EMU_BASE + EMU_SIZE

# --- the emulator state buffer (at 0) ---------------------------------------------------------------
S_Q = 0              # water column state [Q, ω1, ω2] (speeds held over the step)
S_SCR = 3            # 15 scratch slots of the integrator
S_WP1 = 18           # previous measured speeds [rad/s]
S_WP2 = 19
S_D1 = 20            # filtered dω/dt [rad/s²]
S_D2 = 21
S_SET1 = 22          # last setpoints sent [N·m]
S_SET2 = 23
S_FAULT = 24         # latched fault code
S_TOUT = 25          # consecutive samples outside the stability limits
S_RELEASED = 26      # 1: τ_h is zero (coast-down test)
S_STARTED = 27       # 1: the speed history is initialised
S_BUMPLESS = 28      # 1: the next setpoint is not rate-limited
S_OUT = 29           # last valid outputs: Q, λ1, λ2, ζ, Ch1, Ch2, η1, η2, h1, h2, τh1, τh2, τr1, τr2
S_F1 = 43            # first section of the dω/dt filters [rad/s²]
S_F2 = 44
S_OX1 = 46           # load observer state [θ, ω, τ_L, ρ, b], runner 1 and 2
S_OX2 = 51
S_TD1 = 56           # the drive torque τ_d the observer assumes now [N·m]
S_TD2 = 57
S_CP1 = 58           # steady torque the last setpoints will deliver [N·m]
S_CP2 = 59
S_TH1 = 60           # measured angle (unwrapped, or the running sum of ω·Δt) [rad]
S_TH2 = 61
S_TI1 = 62           # previous angle input [rad]
S_TI2 = 63
S_THS1 = 64          # 1: an angle input has been seen
S_THS2 = 65
S_RELDONE = 66       # 1: the observers know of the release (the AF-PMSM torque is zero)
ES_SIZE = 68

#: Bits of ``have`` in :func:`emulator_step_measured`: which optional measurements are given.
HAVE_SHAFT1 = 1
HAVE_SHAFT2 = 2
HAVE_THETA1 = 4
HAVE_THETA2 = 8
#: Estimators of eq. (9)'s inertia term.
ESTIMATORS = ("observer", "derivative")
#: Above this angle the observer's angle and the measured angle are shifted back together [rad].
_THETA_REBASE = 1.0e4

EmulatorState = namedtuple(
    "EmulatorState",
    ["Q", "lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2", "h1", "h2", "tau_h1",
     "tau_h2", "tau_r1", "tau_r2", "domega1", "domega2", "inside", "fault"])
EmulatorState.__doc__ = """The emulator's state after a step (SPEC §6), all SI.

Q [m³/s]; lambda1, lambda2, zeta [-]; Ch1, Ch2 [-]; eta1, eta2 [-]; h1, h2 [m]; tau_h1, tau_h2
(eq. 3) [N·m]; tau_r1, tau_r2 (eq. 9, before the DTC map) [N·m]; domega1, domega2 (filtered dω/dt)
[rad/s²]; inside (both runners inside the stability limits) [bool]; fault (latched fault code of
:mod:`rptcal.runtime.safety`, 0 when healthy) [int]. After a non-finite input the model values are
those of the last valid step."""

_new_state = tuple.__new__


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
            A loaded bundle (``.tree``, ``.rig``, ``.path``).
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
        from rptcal.tables import TableSet

        if mode not in MODES:
            raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
        where = str(bundle.path)
        tables = TableSet.from_fragment_tree(bundle.tree, source=where)
        if mode not in tables:
            raise BundleError(f"{where}: no /tables/{mode} groups (the emulator needs the "
                              f"{mode}-mode C_h, η tables)")
        J_a, J_b, fa, fb, dtc = [], [], [], [], []
        airgap, J_im, f_im, lags = [], [], [], []
        for r in ("runner1", "runner2"):
            J_a.append(_attr(bundle, f"/inertia/hydraulic/{r}", "J", "J_a"))
            J_b.append(_attr(bundle, f"/inertia/emulator/{r}", "J", "J_b"))
            fa.append(LinearFriction(_attr(bundle, f"/friction/hydraulic/{r}", "alpha", "τ_fa"),
                                     _attr(bundle, f"/friction/hydraulic/{r}", "beta", "τ_fa")))
            node = _group(bundle, f"/friction/emulator/{r}", "τ_fb")
            if "omega_fb" not in node.datasets or "tau_fb" not in node.datasets:
                raise BundleError(f"{where}: /friction/emulator/{r} has no 'omega_fb', 'tau_fb' "
                                  "(eq. 9's friction term τ_fb is not resolved; rebuild the "
                                  "bundle with the AF-PMSM and IM friction fragments)")
            try:
                fb.append(FrictionTable(node.datasets["omega_fb"], node.datasets["tau_fb"]))
            except InputError as exc:
                raise BundleError(f"{where}: /friction/emulator/{r}: {exc}") from None
            airgap.append(node.attrs.get("eq9_friction", "drivetrain") != "pmsm")
            f_im.append(FrictionTable(node.datasets["omega_im"], node.datasets["tau_im"])
                        if "omega_im" in node.datasets and "tau_im" in node.datasets else None)
            J_im.append(_inertia_split(bundle, f"/friction/emulator/{r}", J_b[-1]))
            gp = f"/dtc/{r}"
            if bundle.has(gp):
                try:
                    dtc.append(DTCCalibration.from_node(bundle.group(gp)))
                except InputError as exc:
                    raise BundleError(f"{where}: {gp}: {exc}") from None
                lags.append(_optional_attr(bundle, gp, "drive_lag"))
            else:
                dtc.append(None)
                lags.append(None)
        J_im = [j if j is not None and 0.0 < j < jb else None for j, jb in zip(J_im, J_b,
                                                                                strict=True)]
        return cls(rig=bundle.rig, mode=mode, fallhead=float(fallhead), tables=tables[mode],
                   J_a=tuple(J_a), friction_a=tuple(fa), J_b=tuple(J_b), friction_b=tuple(fb),
                   dtc=tuple(dtc), airgap=tuple(airgap), J_im=tuple(J_im),
                   friction_im=tuple(f_im), drive_lag=tuple(lags))


def _group(bundle, path: str, what: str):
    if not bundle.has(path):
        raise BundleError(f"{bundle.path}: no group {path} (the emulator needs {what})")
    return bundle.group(path)


def _inertia_split(bundle, path: str, J_b: float) -> float | None:
    """The IM side of the drivetrain inertia, J_im, from the machines' step inertias that
    ``fit-friction`` stores (``J_im``, ``J_pmsm``): with both, J_b·J_im/(J_im + J_pmsm) (their
    ratio, so that a common error of the method cancels); with one, J_im or J_b − J_pmsm."""
    j_im = _optional_attr(bundle, path, "J_im")
    j_pm = _optional_attr(bundle, path, "J_pmsm")
    if j_im is not None and j_pm is not None and j_im > 0.0 and j_pm > 0.0:
        return J_b * j_im / (j_im + j_pm)
    if j_im is not None and 0.0 < j_im < J_b:
        return j_im
    if j_pm is not None and 0.0 < j_pm < J_b:
        return J_b - j_pm
    return None


def _optional_attr(bundle, path: str, name: str) -> float | None:
    """A finite numeric attribute if the group has it, else None."""
    if not bundle.has(path):
        return None
    value = bundle.group(path).attrs.get(name)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _attr(bundle, path: str, name: str, what: str) -> float:
    node = _group(bundle, path, what)
    if name not in node.attrs:
        raise BundleError(f"{bundle.path}: {path} has no attribute '{name}' (the emulator needs "
                          f"{what})")
    try:
        value = float(node.attrs[name])
    except (TypeError, ValueError):
        raise BundleError(f"{bundle.path}: {path} attribute '{name}' is not a number") from None
    if not math.isfinite(value):
        raise BundleError(f"{bundle.path}: {path} attribute '{name}' is not finite")
    return value


@dataclass(frozen=True)
class EmulatorOptions:
    """Runtime options of the emulator.

    Parameters
    ----------
    dt : float
        Sample time Δt [s].
    derivative_filter : float
        Time constant T_f of the dω/dt filter (0: plain backward difference), see
        :mod:`rptcal.runtime.derivative` [s].
    lambda_fault_time : float
        How long the operating point may stay outside the stability limits before the emulator
        trips [s].
    fault_ramp_time : float
        Time to ramp a setpoint of ``torque_max`` to zero after a trip (the ramp rate is
        ``torque_max/fault_ramp_time``, at most ``torque_rate_max``) [s].
    estimator : {"observer", "derivative"}
        How eq. (9)'s inertia term is formed: the load observer with the model-following form
        (:mod:`rptcal.runtime.observer`, the default) or the filtered dω/dt of
        :mod:`rptcal.runtime.derivative` (eq. 9 as printed, for comparison).
    observer_bandwidth : float or None
        Bandwidth f_o of the load observer (None: :data:`BANDWIDTH_SHAFT` when the shaft torque
        is used, :data:`BANDWIDTH_ANGLE` from the encoder alone) [Hz].
    encoder_ppr : int
        Pulses per revolution of the encoder whose angle or count-difference speed the emulator
        receives (quadrature, 4·ppr counts); sets the observer's angle noise [-].
    shaft_noise : float
        Standard deviation of the shaft-torque sensor's noise [N·m].
    drive_lag : float or None
        The drives' torque lag used by the observer when the bundle has none identified
        (None: 4 ms, a typical DTC torque response) [s].
    prediction : bool
        Predict the load and the speed for the hydraulic model over the drive's lag and the
        sample hold (``h = T_d + Δt/2``).
    use_shaft_torque : bool
        Use the shaft torque when :meth:`Emulator.step` receives it (and the bundle knows the
        drivetrain's IM/AF-PMSM inertia split).
    """

    dt: float = 1e-3
    derivative_filter: float = 0.02
    lambda_fault_time: float = 0.5
    fault_ramp_time: float = 0.5
    estimator: str = "observer"
    observer_bandwidth: float | None = None
    encoder_ppr: int = 1024
    shaft_noise: float = 0.2
    drive_lag: float | None = None
    prediction: bool = True
    use_shaft_torque: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and 0.0 < self.dt <= 0.1):
            raise InputError(f"dt = {self.dt!r}: must be in (0, 0.1] s")
        for name in ("derivative_filter", "lambda_fault_time", "fault_ramp_time"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"{name} = {v!r}: must be a finite number ≥ 0 s")
        if self.estimator not in ESTIMATORS:
            raise InputError(f"estimator = {self.estimator!r}: expected 'observer' or "
                             "'derivative'")
        if self.observer_bandwidth is not None and not (
                math.isfinite(self.observer_bandwidth) and
                0.0 < self.observer_bandwidth < 0.25 / self.dt):
            raise InputError(f"observer_bandwidth = {self.observer_bandwidth!r}: must be in "
                             f"(0, {0.25 / self.dt:g}) Hz (a quarter of the sample rate)")
        if isinstance(self.encoder_ppr, bool) or int(self.encoder_ppr) != self.encoder_ppr \
                or not 1 <= self.encoder_ppr <= 10**7:
            raise InputError(f"encoder_ppr = {self.encoder_ppr!r}: must be a whole number in "
                             "[1, 10000000]")
        if not (math.isfinite(self.shaft_noise) and self.shaft_noise > 0.0):
            raise InputError(f"shaft_noise = {self.shaft_noise!r}: must be > 0 N·m")
        if self.drive_lag is not None and not (math.isfinite(self.drive_lag)
                                               and 0.0 <= self.drive_lag <= 1.0):
            raise InputError(f"drive_lag = {self.drive_lag!r}: must be in [0, 1] s")


def _friction_table(pack: Pack, table, name: str) -> int:
    omega = np.asarray(table.omega, dtype=float)
    return pack_table1d(pack, omega, table.tau, name, odd=bool(omega[0] >= 0.0))


def pack_emulator(pack: Pack, params: EmulatorParams, options: EmulatorOptions) -> None:
    """Fill the hydraulic blocks and the emulator block of a parameter buffer.

    Parameters
    ----------
    pack : Pack
        The buffer under construction, with at least :data:`EMULATOR_SIZE` fixed slots.
    params : EmulatorParams
        The emulator's parameters.
    options : EmulatorOptions
        Its runtime options.
    """
    pack_hydraulics(pack, params.rig, params.mode, params.fallhead, params.tables)
    lim = params.rig.limits
    e = EMU_BASE
    dt = options.dt
    pack.set(e + E_DT, dt)
    pack.set(e + E_JA1, params.J_a[0])
    pack.set(e + E_JA2, params.J_a[1])
    pack.set(e + E_JB1, params.J_b[0])
    pack.set(e + E_JB2, params.J_b[1])
    pack.set(e + E_ALPHA1, params.friction_a[0].alpha)
    pack.set(e + E_BETA1, params.friction_a[0].beta)
    pack.set(e + E_ALPHA2, params.friction_a[1].alpha)
    pack.set(e + E_BETA2, params.friction_a[1].beta)
    pack.set(e + E_FB1, _friction_table(pack, params.friction_b[0], "runner1 tau_fb"))
    pack.set(e + E_FB2, _friction_table(pack, params.friction_b[1], "runner2 tau_fb"))
    for slot, cal, r in ((E_DTC1, params.dtc[0], "runner1"), (E_DTC2, params.dtc[1], "runner2")):
        if cal is None:
            pack.set(e + slot, -1.0)
        else:
            pack.set(e + slot, pack_table2d(pack, cal.tau_target, cal.omega, cal.tau_setpoint,
                                            f"{r} DTC calibration"))
    pack.set(e + E_FILTER_A, filter_coefficient(dt, options.derivative_filter))
    pack.set(e + E_TORQUE_MAX, lim.torque_max)
    pack.set(e + E_STEP_MAX, lim.torque_rate_max * dt)
    pack.set(e + E_OMEGA_MAX, lim.omega_max)
    pack.set(e + E_LAMBDA_STEPS, math.ceil(options.lambda_fault_time / dt - 1e-9))
    ramp = lim.torque_max / options.fault_ramp_time if options.fault_ramp_time > 0 else math.inf
    pack.set(e + E_RAMP_STEP, min(ramp, lim.torque_rate_max) * dt)
    pack.set(e + E_ESTIMATOR, 1.0 if options.estimator == "observer" else 0.0)
    quantum = 2.0 * math.pi / (4.0 * options.encoder_ppr)
    for i, (so, sf, sa) in enumerate(((E_OBS1, E_FI1, E_AIRGAP1), (E_OBS2, E_FI2, E_AIRGAP2))):
        r = f"runner{i + 1}"
        J_im = params.J_im[i] if options.use_shaft_torque else None
        bandwidth = options.observer_bandwidth
        if bandwidth is None:
            bandwidth = BANDWIDTH_SHAFT if J_im is not None else BANDWIDTH_ANGLE
        design = design_observer(params.J_b[i], dt, bandwidth=bandwidth,
                                 angle_quantum=quantum, shaft_noise=options.shaft_noise,
                                 J_im=J_im)
        lag = observer_drive_lag(params, options, i)
        horizon = lag + 0.5 * dt if options.prediction else 0.0
        pack.set(e + so, pack_observer_block(pack, design, J_b=params.J_b[i], J_im=J_im,
                                             drive_lag=lag, dt=dt, horizon=horizon))
        im = params.friction_im[i]
        pack.set(e + sf, -1.0 if im is None else _friction_table(pack, im, f"{r} IM friction"))
        pack.set(e + sa, 1.0 if params.airgap[i] else 0.0)


#: Default observer bandwidth with the shaft torque [Hz]: the sensor measures the load directly,
#: the angle only anchors it, so the bandwidth is limited by the drive's lag, not by noise.
BANDWIDTH_SHAFT = 16.0
#: Default observer bandwidth from the encoder angle alone [Hz]: the load is then the second
#: difference of a quantised angle, and its noise, ∝ f_o², sets the limit (docs/inertia-emulation.md).
BANDWIDTH_ANGLE = 12.0
#: The drive lag the observer assumes when neither the bundle nor the options give one [s].
DEFAULT_DRIVE_LAG = 4e-3


def observer_drive_lag(params: EmulatorParams, options: EmulatorOptions, index: int) -> float:
    """The drive torque lag the load observer assumes for drivetrain ``index`` (0 or 1) [s].

    The options' ``drive_lag`` if set, else the bundle's identified lag (``/dtc/runner{i}``
    attribute ``drive_lag``), else :data:`DEFAULT_DRIVE_LAG`.
    """
    if options.drive_lag is not None:
        return float(options.drive_lag)
    lag = params.drive_lag[index]
    return float(lag) if lag is not None else DEFAULT_DRIVE_LAG


def reset_emulator_state(P, S, omega1: float, omega2: float, *, bumpless: bool = False) -> bool:
    """Initialise an emulator state buffer at the given speeds.

    The flow starts at the steady (quasi-static) value for these speeds, the derivative filter at
    zero acceleration, the fault is cleared and the setpoints start at zero; with ``bumpless`` the
    first step's setpoint is not rate-limited and the load observer starts in the steady state of
    these speeds (load = drive torque = the steady eq. (9) torque), for simulations that start in
    steady state.

    Parameters
    ----------
    P, S : buffer
        Parameter and state buffers of the emulator.
    omega1, omega2 : float
        Speeds at the start [rad/s].
    bumpless : bool
        Skip the rate limit on the first step and start the observer in steady state.

    Returns
    -------
    bool
        Whether the start point has a steady flow inside the stability limits.
    """
    for i in range(ES_SIZE):
        S[i] = 0.0
    w1, w2 = float(omega1), float(omega2)
    ok = False
    q = 0.0
    if math.isfinite(w1) and math.isfinite(w2):
        q, ok = quasi_static_flow(P, w1, w2, 0.0)
        S[S_WP1] = w1
        S[S_WP2] = w2
        S[S_STARTED] = 1.0
        S[S_OX1 + 1] = w1
        S[S_OX2 + 1] = w2
    S[S_Q] = max(float(q), float(P[RPT_BASE + R_Q_MIN]))
    S[S_BUMPLESS] = 1.0 if bumpless else 0.0
    if bumpless and S[S_STARTED] > 0.5:
        steady_load(P, S, w1, w2)
    return bool(ok)


@kernel
def steady_load(P, S, omega1, omega2):
    """Put the load observers in the steady state of these speeds: τ_L = τ_d = steady τ_r."""
    e = EMU_BASE
    op = operating_point(P, S[S_Q], omega1, omega2)
    t1 = op[9] + (friction_table_torque(P, int(P[e + E_FB1]), omega1)
                  - linear_friction(P[e + E_ALPHA1], P[e + E_BETA1], omega1))
    t2 = op[10] + (friction_table_torque(P, int(P[e + E_FB2]), omega2)
                   - linear_friction(P[e + E_ALPHA2], P[e + E_BETA2], omega2))
    if math.isfinite(t1) and math.isfinite(t2):
        S[S_OX1 + 2] = t1
        S[S_OX2 + 2] = t2
        S[S_TD1] = t1
        S[S_TD2] = t2
        S[S_CP1] = t1
        S[S_CP2] = t2


@kernel
def _angle(S, sth, sti, sths, omega, theta, use_theta, dt):
    """The measured angle now: the unwrapped ``theta`` or, without it, the sum of ω·Δt [rad]."""
    if use_theta:
        if S[sths] > 0.5:
            d = theta - S[sti]
            d = d - 2.0 * math.pi * math.floor(d / (2.0 * math.pi) + 0.5)
            S[sth] = S[sth] + d
        else:
            S[sths] = 1.0
            S[sth] = S[sth] + omega * dt
        S[sti] = theta
    else:
        S[sth] = S[sth] + omega * dt
    return S[sth]


@kernel
def _observe(P, o, S, ox, std, scp, theta, shaft, use_shaft, tau_fim):
    """One sample of a drivetrain's load observer: drive lag, time and measurement update.

    ``shaft`` is the measured shaft torque [N·m] (used if ``use_shaft``), ``tau_fim`` the IM
    friction to add to it (0 with a shaft-referred drive torque) [N·m].
    """
    c = S[scp]
    td = S[std]
    mean = c + (td - c) * P[o + O_LAGMEAN]
    S[std] = c + (td - c) * P[o + O_LAG]
    observer_predict(P, o, S, ox, mean)
    y2 = 0.0
    if use_shaft:
        y2 = shaft + tau_fim - P[o + O_CD] * S[std]
    observer_update(P, o, S, ox, theta, y2, use_shaft)
    if abs(S[ox]) > _THETA_REBASE:
        shift = S[ox]
        S[ox] = 0.0
        return shift
    return 0.0


@kernel
def emulator_step(P, S, omega1, omega2):
    """One emulator sample from the measured speeds alone (see :func:`emulator_step_measured`)."""
    return emulator_step_measured(P, S, omega1, omega2, 0.0, 0.0, 0.0, 0.0, 0)


@kernel
def emulator_step_measured(P, S, omega1, omega2, tau_shaft1, tau_shaft2, theta1, theta2, have):
    """One emulator sample: measured speeds (and optionally shaft torques, angles) → setpoints.

    Parameters
    ----------
    P : buffer
        Parameter buffer (:func:`pack_emulator`).
    S : buffer
        State buffer (:func:`reset_emulator_state`), updated in place.
    omega1, omega2 : float
        Measured runner speeds [rad/s] (count difference over the last sample).
    tau_shaft1, tau_shaft2 : float
        Measured shaft torques, positive when the IM drives the AF-PMSM [N·m].
    theta1, theta2 : float
        Encoder angles, wrapped or unwrapped [rad].
    have : int
        Which of the optional inputs are given: bits :data:`HAVE_SHAFT1`, :data:`HAVE_SHAFT2`,
        :data:`HAVE_THETA1`, :data:`HAVE_THETA2`.

    Returns
    -------
    tuple
        ``(tau_set1, tau_set2, Q, lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2, h1, h2,
        tau_h1, tau_h2, tau_r1, tau_r2, domega1, domega2, inside, fault)``, the units of
        :class:`EmulatorState`; the setpoints [N·m] are always finite and within the limits.
    """
    e = EMU_BASE
    dt = P[e + E_DT]
    code = input_fault(omega1, omega2, P[e + E_OMEGA_MAX])
    use_s1 = (have & HAVE_SHAFT1) != 0
    use_s2 = (have & HAVE_SHAFT2) != 0
    use_t1 = (have & HAVE_THETA1) != 0
    use_t2 = (have & HAVE_THETA2) != 0
    if ((use_s1 and not math.isfinite(tau_shaft1)) or (use_s2 and not math.isfinite(tau_shaft2))
            or (use_t1 and not math.isfinite(theta1)) or (use_t2 and not math.isfinite(theta2))):
        code = code | FAULT_NONFINITE
    observer = P[e + E_ESTIMATOR] > 0.5
    o1 = int(P[e + E_OBS1])
    o2 = int(P[e + E_OBS2])
    inside = False
    d1 = S[S_D1]
    d2 = S[S_D2]
    c1 = 0.0
    c2 = 0.0
    tr1 = 0.0
    tr2 = 0.0
    if code & FAULT_NONFINITE == 0:
        if S[S_STARTED] < 0.5:
            S[S_WP1] = omega1
            S[S_WP2] = omega2
            S[S_STARTED] = 1.0
            S[S_OX1 + 1] = omega1
            S[S_OX2 + 1] = omega2
        # 2. the inertia term: filtered dω/dt, or the load observers
        a = P[e + E_FILTER_A]
        f1, d1 = filtered_derivative(S[S_F1], S[S_D1], omega1, S[S_WP1], dt, a)
        f2, d2 = filtered_derivative(S[S_F2], S[S_D2], omega2, S[S_WP2], dt, a)
        wq1 = omega1
        wq2 = omega2
        if observer:
            th_1 = _angle(S, S_TH1, S_TI1, S_THS1, omega1, theta1, use_t1, dt)
            th_2 = _angle(S, S_TH2, S_TI2, S_THS2, omega2, theta2, use_t2, dt)
            sh1 = use_s1 and P[o1 + O_SHAFT_OK] > 0.5
            sh2 = use_s2 and P[o2 + O_SHAFT_OK] > 0.5
            fim1 = 0.0
            fim2 = 0.0
            if sh1 and P[e + E_AIRGAP1] > 0.5 and P[e + E_FI1] >= 0.0:
                fim1 = friction_table_torque(P, int(P[e + E_FI1]), omega1)
            if sh2 and P[e + E_AIRGAP2] > 0.5 and P[e + E_FI2] >= 0.0:
                fim2 = friction_table_torque(P, int(P[e + E_FI2]), omega2)
            S[S_TH1] = S[S_TH1] - _observe(P, o1, S, S_OX1, S_TD1, S_CP1, th_1, tau_shaft1, sh1,
                                           fim1)
            S[S_TH2] = S[S_TH2] - _observe(P, o2, S, S_OX2, S_TD2, S_CP2, th_2, tau_shaft2, sh2,
                                           fim2)
            d1 = (S[S_TD1] - S[S_OX1 + 2]) / P[e + E_JB1]
            d2 = (S[S_TD2] - S[S_OX2 + 2]) / P[e + E_JB2]
            # the torques computed now act a horizon h later (drive lag + half a sample): the
            # hydraulic model and the friction terms are evaluated at the speed predicted for
            # then, as the load is (docs/inertia-emulation.md §3)
            wq1 = S[S_OX1 + 1] + P[o1 + O_HORIZON] * d1
            wq2 = S[S_OX2 + 1] + P[o2 + O_HORIZON] * d2
        # 3. flow rate
        q_old = S[S_Q]
        if P[CON_BASE + C_WATER_INERTIA] > 0.5:
            S[S_Q + 1] = wq1
            S[S_Q + 2] = wq2
            _water_column_step(0.0, dt, P, S, S_Q, 3, S_SCR)
            q = S[S_Q]
        else:
            q, ok = quasi_static_flow(P, wq1, wq2, q_old)
        qmin = P[RPT_BASE + R_Q_MIN]
        if not math.isfinite(q):
            q = q_old
            code = code | FAULT_NONFINITE
        elif q < qmin:
            q = qmin
        S[S_Q] = q
        # 4. QSS RPT model
        (lam1, lam2, zeta, ch1, ch2, eta1, eta2, h1, h2, th1, th2,
         inside) = operating_point(P, q, wq1, wq2)
        released = S[S_RELEASED] > 0.5
        if released:
            th1 = 0.0
            th2 = 0.0
        # 5. eq. (9)
        fb1 = friction_table_torque(P, int(P[e + E_FB1]), wq1)
        fb2 = friction_table_torque(P, int(P[e + E_FB2]), wq2)
        if released and observer and S[S_RELDONE] < 0.5:
            # the release sets the AF-PMSM torque to zero: a known step of the load, which the
            # observers take at once instead of discovering it from the angle
            S[S_RELDONE] = 1.0
            S[S_OX1 + 2] = fb1
            S[S_OX1 + 3] = 0.0
            S[S_OX2 + 2] = fb2
            S[S_OX2 + 3] = 0.0
        fa1 = linear_friction(P[e + E_ALPHA1], P[e + E_BETA1], wq1)
        fa2 = linear_friction(P[e + E_ALPHA2], P[e + E_BETA2], wq2)
        if observer:
            tr1 = model_following_torque(th1, P[e + E_JA1], P[e + E_JB1],
                                         S[S_OX1 + 2] + P[o1 + O_HORIZON] * S[S_OX1 + 3], fb1, fa1)
            tr2 = model_following_torque(th2, P[e + E_JA2], P[e + E_JB2],
                                         S[S_OX2 + 2] + P[o2 + O_HORIZON] * S[S_OX2 + 3], fb2, fa2)
        else:
            tr1 = runner_torque(th1, P[e + E_JA1], P[e + E_JB1], d1, fb1, fa1)
            tr2 = runner_torque(th2, P[e + E_JA2], P[e + E_JB2], d2, fb2, fa2)
        # 6. DTC calibration
        c1 = calibrated_setpoint(P, int(P[e + E_DTC1]), tr1, wq1)
        c2 = calibrated_setpoint(P, int(P[e + E_DTC2]), tr2, wq2)
        if not (math.isfinite(c1) and math.isfinite(c2) and math.isfinite(d1)
                and math.isfinite(d2)):
            code = code | FAULT_NONFINITE
        else:
            S[S_WP1] = omega1
            S[S_WP2] = omega2
            S[S_F1] = f1
            S[S_F2] = f2
            S[S_D1] = d1
            S[S_D2] = d2
            o = S_OUT
            S[o] = q
            S[o + 1] = lam1
            S[o + 2] = lam2
            S[o + 3] = zeta
            S[o + 4] = ch1
            S[o + 5] = ch2
            S[o + 6] = eta1
            S[o + 7] = eta2
            S[o + 8] = h1
            S[o + 9] = h2
            S[o + 10] = th1
            S[o + 11] = th2
            S[o + 12] = tr1
            S[o + 13] = tr2
        # λ watchdog (off after the release: τ_h is no longer used)
        if inside or released:
            S[S_TOUT] = 0.0
        else:
            S[S_TOUT] = S[S_TOUT] + 1.0
            if S[S_TOUT] > P[e + E_LAMBDA_STEPS]:
                code = code | FAULT_LAMBDA
    fault = int(S[S_FAULT]) | code
    S[S_FAULT] = float(fault)
    last1 = S[S_SET1]
    last2 = S[S_SET2]
    if fault != 0:
        set1 = ramp_to_zero(last1, P[e + E_RAMP_STEP])
        set2 = ramp_to_zero(last2, P[e + E_RAMP_STEP])
        S[S_CP1] = set1
        S[S_CP2] = set2
    else:
        step = P[e + E_STEP_MAX]
        if S[S_BUMPLESS] > 0.5:
            step = math.inf
            S[S_BUMPLESS] = 0.0
        set1 = limit_setpoint(c1, last1, P[e + E_TORQUE_MAX], step)
        set2 = limit_setpoint(c2, last2, P[e + E_TORQUE_MAX], step)
        # the steady torque these setpoints deliver, in the terms of τ_r (calibration slope ≈ 1)
        S[S_CP1] = tr1 + (set1 - c1)
        S[S_CP2] = tr2 + (set2 - c2)
    S[S_SET1] = set1
    S[S_SET2] = set2
    o = S_OUT
    return (set1, set2, S[o], S[o + 1], S[o + 2], S[o + 3], S[o + 4], S[o + 5], S[o + 6],
            S[o + 7], S[o + 8], S[o + 9], S[o + 10], S[o + 11], S[o + 12], S[o + 13],
            S[S_D1], S[S_D2], inside, fault)


class Emulator:
    """The emulator runtime for a real (or simulated) 1 kHz loop.

    Parameters
    ----------
    params : EmulatorParams
        Tables, friction, inertia, DTC calibration and rig.
    options : EmulatorOptions, optional
        Sample time, derivative filter, λ fault time, fault ramp (defaults when omitted).
    **kwargs
        Individual options, overriding ``options`` (``dt=``, ``derivative_filter=``…).

    Notes
    -----
    Call :meth:`reset` with the speeds at the start, then :meth:`step` once per sample. The
    emulator trips (holds and ramps the setpoints to zero, raises ``state.fault``) on a non-finite
    input or result, on overspeed, and when the operating point stays outside the stability limits
    for ``lambda_fault_time``; a trip is latched until :meth:`reset`. :attr:`backend` says whether
    the step kernel is compiled (numba) or interpreted.
    """

    def __init__(self, params: EmulatorParams, options: EmulatorOptions | None = None,
                 **kwargs) -> None:
        if options is None:
            options = EmulatorOptions(**kwargs)
        elif kwargs:
            options = EmulatorOptions(**{**options.__dict__, **kwargs})
        self.params = params
        self.options = options
        pack = Pack(EMULATOR_SIZE)
        pack_emulator(pack, params, options)
        self.P = pack.buffer()
        self.S = kernel_buffer(np.zeros(ES_SIZE))
        self._started = False

    @classmethod
    def from_bundle(cls, path: str | os.PathLike, mode: str, fallhead: float,
                    options: EmulatorOptions | None = None, **kwargs) -> Emulator:
        """An emulator from a parameter bundle (SPEC §5, §6).

        Parameters
        ----------
        path : path
            The bundle file (loaded and verified with :func:`rptcal.bundle.load`).
        mode : {"pump", "turbine"}
            Operating mode.
        fallhead : float
            Δh [m].
        options : EmulatorOptions, optional
            Runtime options.
        **kwargs
            Individual options (``dt=``, ``derivative_filter=``, ``lambda_fault_time=``,
            ``fault_ramp_time=``).

        Returns
        -------
        Emulator
        """
        from rptcal.bundle import load

        params = EmulatorParams.from_bundle(load(path), mode, fallhead)
        return cls(params, options, **kwargs)

    @property
    def backend(self) -> str:
        """``"numba"`` or ``"python"``: how the step kernel runs."""
        from rptcal.integrator import kernel_backend

        return kernel_backend()

    def reset(self, omega1: float, omega2: float, *, bumpless: bool = False) -> bool:
        """Start (or restart after a fault) at the measured speeds.

        Parameters
        ----------
        omega1, omega2 : float
            Measured speeds now [rad/s].
        bumpless : bool
            Let the first setpoint jump to its value without the rate limit (for a loop that
            starts in steady state, e.g. a simulation); default: ramp up from zero.

        Returns
        -------
        bool
            Whether the speeds give a steady flow inside the stability limits.
        """
        self._started = True
        return reset_emulator_state(self.P, self.S, omega1, omega2, bumpless=bumpless)

    def step(self, omega1: float, omega2: float, *, tau_shaft1: float | None = None,
             tau_shaft2: float | None = None, theta1: float | None = None,
             theta2: float | None = None) -> tuple[float, float, EmulatorState]:
        """One sample: measurements → DTC-calibrated, limited torque setpoints.

        Parameters
        ----------
        omega1, omega2 : float
            Measured runner speeds (the encoder's count difference over the last sample)
            [rad/s].
        tau_shaft1, tau_shaft2 : float, optional
            Shaft torques of the sensors between each IM and its AF-PMSM, positive when the IM
            drives the AF-PMSM (the sign of τ_r); used by the load observer when the bundle knows
            the drivetrain's inertia split [N·m].
        theta1, theta2 : float, optional
            Encoder angles, wrapped or unwrapped (the runtime unwraps); without them the angle
            is the running sum of the speeds [rad].

        Returns
        -------
        (float, float, EmulatorState)
            ``tau_set1``, ``tau_set2`` [N·m] (always finite, within the drive limits) and the
            model's state. A non-finite optional input is a fault like a non-finite speed.
        """
        if not self._started:
            self.reset(omega1, omega2)
        have = 0
        s1 = s2 = t1 = t2 = 0.0
        if tau_shaft1 is not None:
            have |= HAVE_SHAFT1
            s1 = float(tau_shaft1)
        if tau_shaft2 is not None:
            have |= HAVE_SHAFT2
            s2 = float(tau_shaft2)
        if theta1 is not None:
            have |= HAVE_THETA1
            t1 = float(theta1)
        if theta2 is not None:
            have |= HAVE_THETA2
            t2 = float(theta2)
        if have:
            r = emulator_step_measured(self.P, self.S, float(omega1), float(omega2), s1, s2, t1,
                                       t2, have)
        else:
            r = emulator_step(self.P, self.S, float(omega1), float(omega2))
        return r[0], r[1], _new_state(EmulatorState, r[2:])

    def release(self) -> None:
        """Set τ_h to zero from the next step on (the coast-down test of paper §5)."""
        self.S[S_RELEASED] = 1.0

    @property
    def fault(self) -> int:
        """The latched fault code (0: healthy), see :mod:`rptcal.runtime.safety`."""
        return int(self.S[S_FAULT])
