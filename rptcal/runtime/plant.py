# Over 600 lines: the two closed-loop models (emulator rig, hydraulic setup) share their buffer layout,
# PI controllers, encoder model and integrator calls; split, the slots would leave the code that reads them.
"""Models for closed-loop tests: the emulator-rig plant and the hydraulic-setup reference.

``rptcal emulate`` (SPEC §6) runs a test case offline twice, under the same speed references and
the same AF-PMSM speed controllers:

**The emulator rig** (subscript b, the plant the emulator drives): per drivetrain one rigid body of
inertia J_b (induction machine, torque sensor and AF-PMSM)::

    J_b·dω/dt = τ_s − τ_f,PMSM(ω) − τ_m

where τ_s is the torque the induction machine delivers at the torque sensor and τ_f,PMSM the
friction beyond the sensor (the bundle's AF-PMSM friction table). The drive answers the setpoint
τ̂* with its measured steady response τ̂* + ε(τ̂*, ω) (the bundle's DTC error map, paper Fig. 8;
without a map, an ideal air-gap torque τ̂* − τ_f,IM(ω)) reached through a first-order lag of time
constant ``drive_lag``. The lag is integrated exactly over each sample (zero-order hold of the
setpoint and of ε at the sample's speed).

**The hydraulic setup** (subscript a, the reference the emulation must follow): the RPT in its
conduit with the same QSS model and water column as the emulator, and per runner::

    J_a·dω/dt = τ_h − τ_m − τ_fa(ω)          (eq. 7)

with τ_h the hydraulic torque (eq. 3) directly and τ_fa eq. (10).

**The AF-PMSMs** of both setups hold the speed references with a PI controller with clamping
anti-windup: ``u = k_p·e + I`` with e = ω_ref − ω_meas, u clamped to ±``torque_max``, and I
integrates k_i·e only while u is not saturated or e drives it back (I itself is kept within
±``torque_max``); the PMSM torque is τ_m = −u (SPEC §1: τ_m brakes when positive). Optional encoder
quantisation: the speed each controller and the emulator see is the count difference of a
quadrature encoder (4·``encoder_ppr`` counts per revolution) over one sample.

After a trip (``trip_at``) τ_m = 0 in both setups while the water keeps acting (pump trip, load
rejection). After the release (``release_at``) τ_m = 0 in both setups and τ_h = 0 in the reference (the
emulator zeroes its own τ_h), so both drivetrains coast down under friction alone (paper §5).

Both models advance with the project's one integrator (:func:`rptcal.integrator.rk4_kernel`) at
the emulator's sample time; all per-step functions are kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rptcal.dtc import DTCErrorMap
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable, LinearFriction
from rptcal.integrator import kernel, rk4_kernel
from rptcal.interp import interp_linear
from rptcal.runtime.conduit import C_INERTANCE, C_WATER_INERTIA, CON_BASE, head_loss, quasi_static_flow
from rptcal.runtime.correction import friction_table_torque, linear_friction
from rptcal.runtime.lookup import A_N, A_XS, Pack, locate, lookup2d_odd, pack_table2d
from rptcal.runtime.rpt import R_TURBINE, RPT_BASE, operating_point
from rptcal.runtime.step import EMULATOR_SIZE, ES_SIZE, _friction_table

__all__ = [
    "SpeedController",
    "EmulatorRig",
    "HydraulicSetup",
    "PLANT_BASE",
    "REF_BASE",
    "SIM_SIZE",
    "PS_BASE",
    "RS_BASE",
    "STATE_SIZE",
    "pack_plant",
    "pack_reference",
    "pi_control",
    "encoder_speed",
    "plant_measure",
    "plant_control",
    "plant_advance",
    "reference_measure",
    "reference_control",
    "reference_advance",
    "plant_angles",
    "Cogging",
]

# --- parameter blocks -----------------------------------------------------------------------------
PLANT_BASE = EMULATOR_SIZE
PL_J1 = 0            # J_b [kg·m²]
PL_J2 = 1
PL_FP1 = 2           # offsets of the AF-PMSM friction tables
PL_FP2 = 3
PL_ERR1 = 4          # offsets of the DTC error maps (−1: none)
PL_ERR2 = 5
PL_IM1 = 6           # offsets of the IM friction tables (−1: none; used without an error map)
PL_IM2 = 7
PL_LAG1 = 8          # drive torque lag [s]
PL_LAG2 = 9
PL_QUANTUM = 10      # encoder angle quantum [rad] (0: exact speed)
PL_KP1 = 11          # PI gains [N·m·s/rad], [N·m/rad] and torque limit [N·m] of each AF-PMSM
PL_KI1 = 12
PL_TMAX1 = 13
PL_KP2 = 14
PL_KI2 = 15
PL_TMAX2 = 16
PL_DT = 17           # sample time [s]
PL_JIM1 = 18         # inertia on the IM side of the torque sensor (0: unknown) [kg·m²]
PL_JIM2 = 19
PL_AIRGAP = 20       # 1: the error maps are air-gap errors e (τ_air = τ̂ + e), IM friction apart
PL_COG1 = 21         # cogging of AF-PMSM 1: amplitude [N·m], periods per rev [-], phase [rad]
PL_COG2 = 24
PL_PMSM_LAG = 27     # torque lag of the AF-PMSM drives (both setups) [s]
PL_NOISE = 28        # shaft-torque sensor noise, std [N·m]
PL_OFF1 = 29         # shaft-torque sensor zero offsets [N·m]
PL_OFF2 = 30
PL_HAVE = 31         # what the emulator is given (bits of rptcal.runtime.emulator.HAVE_*)
PL_SEED = 32         # seed of the sensor-noise generator
PL_DECAY = 33        # lag factors exp(−s/lag) at s = 0, Δt/2, Δt of drive 1, drive 2, AF-PMSMs
PLANT_SIZE = 48

REF_BASE = PLANT_BASE + PLANT_SIZE
RF_J1 = 0            # J_a [kg·m²]
RF_J2 = 1
RF_ALPHA1 = 2        # eq. (10) α [N·m·s], β [N·m]
RF_BETA1 = 3
RF_ALPHA2 = 4
RF_BETA2 = 5
REF_SIZE = 8
#: Fixed size of a closed-loop parameter buffer (hydraulics, emulator, plant, reference).
SIM_SIZE = REF_BASE + REF_SIZE

# --- state blocks (after the emulator's state) ------------------------------------------------------
PS_BASE = ES_SIZE
PS_X = 0             # [θ1, ω1, θ2, ω2]
PS_SCR = 4           # 20 scratch slots
PS_T0 = 24           # start of the current sample [s]
PS_TS1 = 25          # sensor torque at the start of the sample [N·m]
PS_TS2 = 26
PS_TT1 = 27          # its target (steady drive response) over the sample [N·m]
PS_TT2 = 28
PS_TM1 = 29          # AF-PMSM torque over the sample [N·m]
PS_TM2 = 30
PS_I1 = 31           # PI integrators [N·m]
PS_I2 = 32
PS_C1 = 33           # encoder counts at the previous sample
PS_C2 = 34
PS_WM1 = 35          # measured speeds [rad/s]
PS_WM2 = 36
PS_RELEASED = 37
PS_TMA1 = 38         # AF-PMSM torque acting at the start of the sample (its lag) [N·m]
PS_TMA2 = 39
PS_RNG = 40          # state of the sensor-noise generator
PS_SH1 = 41          # shaft-torque sensor readings now [N·m]
PS_SH2 = 42
PS_TRIPPED = 43      # 1: the AF-PMSM torques are zero (a trip), the water keeps acting
PS_CELL = 44         # the cells last used in the friction tables: AF-PMSM 1, 2, IM 1, 2 (5 each)
PS_SIZE = 64

RS_BASE = PS_BASE + PS_SIZE
RS_X = 0             # [θ1, ω1, θ2, ω2, Q]
RS_SCR = 5           # 25 scratch slots
RS_TM1 = 30
RS_TM2 = 31
RS_I1 = 32
RS_I2 = 33
RS_C1 = 34
RS_C2 = 35
RS_WM1 = 36
RS_WM2 = 37
RS_RELEASED = 38
RS_QGUESS = 39       # warm start of the quasi-static solve [m³/s]
RS_TMA1 = 40         # AF-PMSM torque acting at the start of the sample [N·m]
RS_TMA2 = 41
RS_T0 = 42           # start of the current sample [s]
RS_TRIPPED = 43      # 1: the AF-PMSM torques are zero (a trip), τ_h keeps acting
RS_TH1 = 44          # τ_h1, τ_h2 at the start of the last sample (its first RK4 stage) [N·m]
RS_TH2 = 45
RS_SIZE = 48
#: Size of a closed-loop state buffer (emulator, plant, reference).
STATE_SIZE = RS_BASE + RS_SIZE


# --- parameter objects -------------------------------------------------------------------------------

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
    """The emulator-rig plant (see the module notes).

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


# --- packing -------------------------------------------------------------------------------------------

def pack_plant(pack: Pack, rig: EmulatorRig, controllers: tuple[SpeedController, SpeedController],
               dt: float, encoder_ppr: int = 0, have: int = 0) -> None:
    """Fill the plant block (at :data:`PLANT_BASE`).

    Parameters
    ----------
    pack : Pack
        Buffer with at least :data:`SIM_SIZE` fixed slots.
    rig : EmulatorRig
        The plant.
    controllers : (SpeedController, SpeedController)
        The AF-PMSM speed controllers (used by both setups).
    dt : float
        Sample time [s].
    encoder_ppr : int
        Encoder pulses per revolution (quadrature: 4·ppr counts); 0 for exact speeds.
    have : int
        Which measurements besides the speeds the loop passes to the emulator (bits
        ``HAVE_*`` of :mod:`rptcal.runtime.emulator`).
    """
    b = PLANT_BASE
    pack.set(b + PL_DT, dt)
    pack.set(b + PL_J1, rig.J_b[0])
    pack.set(b + PL_J2, rig.J_b[1])
    for i, (sp, se, si) in enumerate(((PL_FP1, PL_ERR1, PL_IM1), (PL_FP2, PL_ERR2, PL_IM2))):
        r = f"runner{i + 1}"
        pack.set(b + sp, _friction_table(pack, rig.friction_pmsm[i], f"{r} AF-PMSM friction"))
        emap = rig.error_map[i]
        pack.set(b + se, -1.0 if emap is None else
                 pack_table2d(pack, emap.tau_set_meas, emap.omega_meas, emap.error,
                              f"{r} DTC error map", odd=bool(np.min(emap.omega_meas) >= 0.0)))
        im = rig.friction_im[i]
        pack.set(b + si, -1.0 if im is None else _friction_table(pack, im, f"{r} IM friction"))
    pack.set(b + PL_LAG1, rig.lag(0))
    pack.set(b + PL_LAG2, rig.lag(1))
    if encoder_ppr < 0:
        raise InputError(f"encoder_ppr = {encoder_ppr!r}: must be ≥ 0")
    pack.set(b + PL_QUANTUM, 2.0 * math.pi / (4.0 * encoder_ppr) if encoder_ppr else 0.0)
    for (kp, ki, tm), c in zip(((PL_KP1, PL_KI1, PL_TMAX1), (PL_KP2, PL_KI2, PL_TMAX2)),
                               controllers, strict=True):
        pack.set(b + kp, c.kp)
        pack.set(b + ki, c.ki)
        pack.set(b + tm, c.torque_max)
    pack.set(b + PL_JIM1, rig.J_im[0] or 0.0)
    pack.set(b + PL_JIM2, rig.J_im[1] or 0.0)
    pack.set(b + PL_AIRGAP, 1.0 if rig.error_reference == "airgap" else 0.0)
    for slot, cog in ((PL_COG1, rig.cogging[0]), (PL_COG2, rig.cogging[1])):
        pack.set(b + slot, cog.amplitude)
        pack.set(b + slot + 1, cog.periods_per_rev)
        pack.set(b + slot + 2, cog.phase)
    pack.set(b + PL_PMSM_LAG, rig.pmsm_lag)
    pack.set(b + PL_NOISE, rig.shaft_noise)
    pack.set(b + PL_OFF1, rig.shaft_offset[0])
    pack.set(b + PL_OFF2, rig.shaft_offset[1])
    pack.set(b + PL_HAVE, float(have))
    pack.set(b + PL_SEED, float(1 + (int(rig.seed) % 2147483645)))
    for j, lag in enumerate((rig.lag(0), rig.lag(1), rig.pmsm_lag)):
        for k, s in enumerate((0.0, 0.5 * dt, dt)):
            pack.set(b + PL_DECAY + 3 * j + k, math.exp(-s / lag) if lag > 0.0 else 0.0)


def pack_reference(pack: Pack, setup: HydraulicSetup) -> None:
    """Fill the reference block (at :data:`REF_BASE`)."""
    b = REF_BASE
    pack.set(b + RF_J1, setup.J_a[0])
    pack.set(b + RF_J2, setup.J_a[1])
    pack.set(b + RF_ALPHA1, setup.friction_a[0].alpha)
    pack.set(b + RF_BETA1, setup.friction_a[0].beta)
    pack.set(b + RF_ALPHA2, setup.friction_a[1].alpha)
    pack.set(b + RF_BETA2, setup.friction_a[1].beta)


# --- kernels ---------------------------------------------------------------------------------------------

@kernel
def pi_control(kp, ki, tmax, error, integ, dt):
    """PI speed control with clamping anti-windup.

    Parameters
    ----------
    kp, ki : float
        Gains [N·m·s/rad], [N·m/rad].
    tmax : float
        Output limit [N·m].
    error : float
        ω_ref − ω_meas [rad/s].
    integ : float
        Integrator state [N·m].
    dt : float
        Sample time [s].

    Returns
    -------
    (float, float)
        The motoring torque u (τ_m = −u) [N·m] and the new integrator state [N·m].
    """
    u = kp * error + integ
    integrate = True
    if u > tmax:
        u = tmax
        integrate = error < 0.0
    elif u < -tmax:
        u = -tmax
        integrate = error > 0.0
    if integrate:
        integ = integ + ki * error * dt
        if integ > tmax:
            integ = tmax
        elif integ < -tmax:
            integ = -tmax
    return u, integ


@kernel
def encoder_speed(theta, omega, count_prev, quantum, dt):
    """Speed measured by a quadrature encoder over one sample.

    Parameters
    ----------
    theta : float
        Shaft angle now [rad].
    omega : float
        True speed (returned as is when ``quantum`` is 0) [rad/s].
    count_prev : float
        Encoder count at the previous sample.
    quantum : float
        Angle per count [rad]; 0 for an exact measurement.
    dt : float
        Sample time [s].

    Returns
    -------
    (float, float)
        Measured speed [rad/s] and the count now.
    """
    if quantum <= 0.0:
        return omega, 0.0
    count = math.floor(theta / quantum)
    return (count - count_prev) * quantum / dt, count


@kernel
def drive_response(P, o_err, o_im, tau_set, omega):
    """Steady drive torque for the setpoint τ̂ at ω [N·m].

    With sensor-referred error maps (``PL_AIRGAP`` = 0) the torque the sensor reads,
    τ̂ + ε(τ̂, ω) (or τ̂ − τ_f,IM without a map); with air-gap maps the air-gap torque τ̂ + e(τ̂, ω)
    (the IM friction acts apart, in :func:`plant_derivative`).
    """
    if o_err >= 0:
        return tau_set + lookup2d_odd(P, o_err, tau_set, omega)
    if o_im >= 0 and P[PLANT_BASE + PL_AIRGAP] < 0.5:
        return tau_set - friction_table_torque(P, o_im, omega)
    return tau_set


@kernel
def _cell_value(P, o, S, c, x):
    """:func:`rptcal.runtime.lookup.lookup1d` of the table at ``P[o]`` for ``x`` through a cached
    cell: ``S[c:c+5]`` = the cell's range [lo, hi) (±inf at the ends, which extrapolate), its
    value and slope and its left breakpoint. A lookup in the cached cell costs two comparisons;
    else the cell is located and cached. The same numbers as ``lookup1d`` (the cell is the one
    :func:`rptcal.runtime.lookup.locate` finds, the formula the same)."""
    if S[c] <= x < S[c + 1]:
        return S[c + 2] + S[c + 3] * (x - S[c + 4])
    oa = int(P[o])
    k = locate(P, oa, x)
    xs = int(P[oa + A_XS])
    xk = P[xs + k]
    S[c] = -math.inf if k == 0 else xk
    S[c + 1] = math.inf if k == int(P[oa + A_N]) - 2 else P[xs + k + 1]
    S[c + 2] = P[int(P[o + 1]) + k]
    S[c + 3] = P[int(P[o + 2]) + k]
    S[c + 4] = xk
    return S[c + 2] + S[c + 3] * (x - xk)


@kernel
def _friction_cached(P, o, S, c, omega):
    """:func:`rptcal.runtime.correction.friction_table_torque` (odd continuation included)
    through the cached cell ``S[c:c+5]`` of :func:`_cell_value` [N·m]."""
    if P[o + 3] > 0.5:
        if omega > 0.0:
            return _cell_value(P, o, S, c, omega)
        if omega < 0.0:
            return -_cell_value(P, o, S, c, -omega)
        return 0.0
    return _cell_value(P, o, S, c, omega)


@kernel
def _lagged(target, start, decay):
    """First-order lag from ``start`` towards ``target``: ``decay`` = exp(−s/lag) after time s
    (0 without a lag), exact."""
    return target + (start - target) * decay


@kernel
def _stage(P, s):
    """Which of the times 0, Δt/2, Δt into the sample ``s`` [s] is (0, 1, 2): the times at
    which RK4 evaluates the derivative, whose lag factors are in the ``PL_DECAY`` slots."""
    dt = P[PLANT_BASE + PL_DT]
    if s < 0.25 * dt:
        return 0
    if s < 0.75 * dt:
        return 1
    return 2


@kernel
def _rig_torques(P, S, stage, theta, omega, i):
    """Drive torque, AF-PMSM torque and the losses of emulator drivetrain ``i`` (0, 1) at the
    time ``stage`` (0, 1, 2: 0, Δt/2, Δt) into the sample: ``(τ_drive, τ_m, τ_f,PMSM + cogging,
    τ_f,IM)`` [N·m]."""
    b = PLANT_BASE
    ts = _lagged(S[PS_BASE + PS_TT1 + i], S[PS_BASE + PS_TS1 + i], P[b + PL_DECAY + 3 * i + stage])
    tm = _lagged(S[PS_BASE + PS_TM1 + i], S[PS_BASE + PS_TMA1 + i], P[b + PL_DECAY + 6 + stage])
    cog = b + PL_COG1 + 3 * i
    pm = _friction_cached(P, int(P[b + PL_FP1 + i]), S, PS_BASE + PS_CELL + 5 * i, omega)
    if P[cog] > 0.0:
        pm = pm + P[cog] * math.sin(P[cog + 1] * theta + P[cog + 2])
    im = 0.0
    if P[b + PL_AIRGAP] > 0.5 and P[b + PL_IM1 + i] >= 0.0:
        im = _friction_cached(P, int(P[b + PL_IM1 + i]), S, PS_BASE + PS_CELL + 10 + 5 * i,
                              omega)
    return ts, tm, pm, im


@kernel
def plant_derivative(t, S, xo, P, do):
    """Emulator rig: ``[θ1, ω1, θ2, ω2]``, J_b·dω/dt = τ_drive − τ_f,IM − τ_f,PMSM − τ_cog − τ_m.

    τ_drive is the drive's torque through its lag (the sensor-referred torque with the bundle's
    error map, so τ_f,IM is then inside it), τ_m the AF-PMSM torque through its lag.
    """
    b = PLANT_BASE
    stage = _stage(P, t - S[PS_BASE + PS_T0])
    for i in range(2):
        th = S[xo + 2 * i]
        w = S[xo + 2 * i + 1]
        ts, tm, pm, im = _rig_torques(P, S, stage, th, w, i)
        S[do + 2 * i] = w
        S[do + 2 * i + 1] = (ts - im - pm - tm) / P[b + PL_J1 + i]


@kernel
def reference_derivative(t, S, xo, P, do):
    """Hydraulic setup: ``[θ1, ω1, θ2, ω2, Q]``, eq. (7) per runner and the water column."""
    r = REF_BASE
    b = PLANT_BASE
    w1 = S[xo + 1]
    w2 = S[xo + 3]
    q = S[xo + 4]
    water = P[CON_BASE + C_WATER_INERTIA] > 0.5
    if not water:
        q, ok = quasi_static_flow(P, w1, w2, S[RS_BASE + RS_QGUESS])
    op = operating_point(P, q, w1, w2)
    th1 = op[9]
    th2 = op[10]
    stage = _stage(P, t - S[RS_BASE + RS_T0])
    if stage == 0:       # the state at the start of the sample: its τ_h for the run's output
        S[RS_BASE + RS_TH1] = th1
        S[RS_BASE + RS_TH2] = th2
    if S[RS_BASE + RS_RELEASED] > 0.5:
        th1 = 0.0
        th2 = 0.0
    decay = P[b + PL_DECAY + 6 + stage]
    tm1 = _lagged(S[RS_BASE + RS_TM1], S[RS_BASE + RS_TMA1], decay)
    tm2 = _lagged(S[RS_BASE + RS_TM2], S[RS_BASE + RS_TMA2], decay)
    S[do] = w1
    S[do + 1] = (th1 - tm1 - linear_friction(P[r + RF_ALPHA1], P[r + RF_BETA1], w1)) / P[r + RF_J1]
    S[do + 2] = w2
    S[do + 3] = (th2 - tm2 - linear_friction(P[r + RF_ALPHA2], P[r + RF_BETA2], w2)) / P[r + RF_J2]
    if water:
        if P[RPT_BASE + R_TURBINE] > 0.5:
            drive = P[CON_BASE] - op[7] - op[8]
        else:
            drive = op[7] + op[8] - P[CON_BASE]
        S[do + 4] = (drive - head_loss(P, q)) / P[CON_BASE + C_INERTANCE]
    else:
        S[do + 4] = 0.0


_plant_step = rk4_kernel(plant_derivative)
_reference_step = rk4_kernel(reference_derivative)


@kernel
def _measure(P, S, x, c, wm):
    """Encoder speeds of a setup whose state [θ1, ω1, θ2, ω2] is at S[x], previous counts at
    S[c], S[c+1]; the speeds are stored at S[wm], S[wm+1] and returned [rad/s]."""
    b = PLANT_BASE
    q = P[b + PL_QUANTUM]
    dt = P[b + PL_DT]
    wm1, c1 = encoder_speed(S[x], S[x + 1], S[c], q, dt)
    wm2, c2 = encoder_speed(S[x + 2], S[x + 3], S[c + 1], q, dt)
    S[c] = c1
    S[c + 1] = c2
    S[wm] = wm1
    S[wm + 1] = wm2
    return wm1, wm2


@kernel
def _uniform(S, slot):
    """Next number in (0, 1) of the Park–Miller generator whose state is ``S[slot]``."""
    x = S[slot]
    if x < 1.0:
        x = 12345.0
    x = (16807.0 * x) % 2147483647.0
    S[slot] = x
    return x / 2147483647.0


@kernel
def _gauss(S, slot):
    """A standard normal number (Box–Muller on two uniforms of :func:`_uniform`)."""
    u1 = _uniform(S, slot)
    u2 = _uniform(S, slot)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@kernel
def plant_measure(P, S):
    """Encoder speeds of the emulator rig now (stored and returned) [rad/s].

    Also reads the shaft-torque sensors (stored at ``PS_SH1``, ``PS_SH2``): the torque the
    AF-PMSM side takes, J_pmsm·dω/dt + τ_f,PMSM + τ_cog + τ_m, plus the sensor's offset and noise
    (without a known inertia split, the lagged drive torque).
    """
    b = PLANT_BASE
    x = PS_BASE + PS_X
    for i in range(2):
        th = S[x + 2 * i]
        w = S[x + 2 * i + 1]
        ts, tm, pm, im = _rig_torques(P, S, 0, th, w, i)
        jim = P[b + PL_JIM1 + i]
        if jim > 0.0:
            jb = P[b + PL_J1 + i]
            acc = (ts - im - pm - tm) / jb
            shaft = (jb - jim) * acc + pm + tm
        else:
            shaft = ts
        if P[b + PL_NOISE] > 0.0:
            shaft = shaft + P[b + PL_NOISE] * _gauss(S, PS_BASE + PS_RNG)
        S[PS_BASE + PS_SH1 + i] = shaft + P[b + PL_OFF1 + i]
    return _measure(P, S, x, PS_BASE + PS_C1, PS_BASE + PS_WM1)


@kernel
def plant_angles(P, S):
    """The encoder angles of the emulator rig now: count × quantum (the exact angle without an
    encoder) [rad]."""
    q = P[PLANT_BASE + PL_QUANTUM]
    if q > 0.0:
        return S[PS_BASE + PS_C1] * q, S[PS_BASE + PS_C2] * q
    return S[PS_BASE + PS_X], S[PS_BASE + PS_X + 2]


@kernel
def _control(P, S, so, ref1, ref2, wm1, wm2):
    """Both PI controllers on the setup whose integrators are at S[so], S[so+1]."""
    b = PLANT_BASE
    dt = P[b + PL_DT]
    u1, i1 = pi_control(P[b + PL_KP1], P[b + PL_KI1], P[b + PL_TMAX1], ref1 - wm1, S[so], dt)
    u2, i2 = pi_control(P[b + PL_KP2], P[b + PL_KI2], P[b + PL_TMAX2], ref2 - wm2, S[so + 1], dt)
    S[so] = i1
    S[so + 1] = i2
    return -u1, -u2


@kernel
def _pmsm_torques(P, S, stopped, so, wm, tm, ref1, ref2, extra):
    """The AF-PMSM torques τ_m of one setup for this sample: its PI controllers (integrators at
    ``S[so]``) on its measured speeds ``S[wm:wm+2]`` plus the test excitation ``extra``, zero when
    ``stopped`` (after a trip or the release); stored at ``S[tm:tm+2]`` [N·m]."""
    if stopped:
        tm1 = 0.0
        tm2 = 0.0
    else:
        tm1, tm2 = _control(P, S, so, ref1, ref2, S[wm], S[wm + 1])
        tm1 = tm1 + extra
        tm2 = tm2 + extra
    S[tm] = tm1
    S[tm + 1] = tm2
    return tm1, tm2


@kernel
def plant_control(P, S, ref1, ref2, extra):
    """AF-PMSM torques τ_m of the emulator rig for this sample, with the excitation ``extra``
    added; zero after a trip or the release [N·m]."""
    b = PS_BASE
    return _pmsm_torques(P, S, S[b + PS_RELEASED] > 0.5 or S[b + PS_TRIPPED] > 0.5, b + PS_I1,
                         b + PS_WM1, b + PS_TM1, ref1, ref2, extra)


@kernel
def plant_advance(P, S, t, tau_set1, tau_set2):
    """Advance the emulator rig over one sample with the setpoints τ̂* held."""
    b = PLANT_BASE
    dt = P[b + PL_DT]
    x = PS_BASE + PS_X
    S[PS_BASE + PS_TT1] = drive_response(P, int(P[b + PL_ERR1]), int(P[b + PL_IM1]), tau_set1,
                                         S[x + 1])
    S[PS_BASE + PS_TT2] = drive_response(P, int(P[b + PL_ERR2]), int(P[b + PL_IM2]), tau_set2,
                                         S[x + 3])
    S[PS_BASE + PS_T0] = t
    _plant_step(t, dt, P, S, x, 4, PS_BASE + PS_SCR)
    S[PS_BASE + PS_TS1] = _lagged(S[PS_BASE + PS_TT1], S[PS_BASE + PS_TS1], P[b + PL_DECAY + 2])
    S[PS_BASE + PS_TS2] = _lagged(S[PS_BASE + PS_TT2], S[PS_BASE + PS_TS2], P[b + PL_DECAY + 5])
    decay = P[b + PL_DECAY + 8]
    S[PS_BASE + PS_TMA1] = _lagged(S[PS_BASE + PS_TM1], S[PS_BASE + PS_TMA1], decay)
    S[PS_BASE + PS_TMA2] = _lagged(S[PS_BASE + PS_TM2], S[PS_BASE + PS_TMA2], decay)


@kernel
def reference_measure(P, S):
    """Encoder speeds of the hydraulic setup now [rad/s]."""
    return _measure(P, S, RS_BASE + RS_X, RS_BASE + RS_C1, RS_BASE + RS_WM1)


@kernel
def reference_control(P, S, ref1, ref2, extra):
    """AF-PMSM torques τ_m of the hydraulic setup for this sample, with the excitation ``extra``
    added; zero after a trip or the release [N·m]."""
    b = RS_BASE
    return _pmsm_torques(P, S, S[b + RS_RELEASED] > 0.5 or S[b + RS_TRIPPED] > 0.5, b + RS_I1,
                         b + RS_WM1, b + RS_TM1, ref1, ref2, extra)


@kernel
def reference_advance(P, S, t):
    """Advance the hydraulic setup over one sample with τ_m held (through the AF-PMSM lag)."""
    x = RS_BASE + RS_X
    dt = P[PLANT_BASE + PL_DT]
    S[RS_BASE + RS_T0] = t
    _reference_step(t, dt, P, S, x, 5, RS_BASE + RS_SCR)
    decay = P[PLANT_BASE + PL_DECAY + 8]
    S[RS_BASE + RS_TMA1] = _lagged(S[RS_BASE + RS_TM1], S[RS_BASE + RS_TMA1], decay)
    S[RS_BASE + RS_TMA2] = _lagged(S[RS_BASE + RS_TM2], S[RS_BASE + RS_TMA2], decay)
    if P[CON_BASE + C_WATER_INERTIA] < 0.5:
        q, ok = quasi_static_flow(P, S[x + 1], S[x + 3], S[RS_BASE + RS_QGUESS])
        S[x + 4] = q
        S[RS_BASE + RS_QGUESS] = q
