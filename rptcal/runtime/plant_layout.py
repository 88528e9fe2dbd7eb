"""The plant and reference blocks of the closed-loop buffers: their slots and the packers that fill them.

A closed-loop parameter buffer (:data:`SIM_SIZE` fixed slots, the packed tables after them) holds the
emulator's block (:mod:`rptcal.runtime.step`, up to ``EMULATOR_SIZE``), then the plant block at
:data:`PLANT_BASE` (the emulator rig and the AF-PMSM speed controllers of both setups) and the
reference block at :data:`REF_BASE` (the hydraulic setup's drivetrains). A closed-loop state buffer
(:data:`STATE_SIZE`) holds the emulator's state, then the emulator rig's at :data:`PS_BASE` and the
hydraulic setup's at :data:`RS_BASE`. :func:`pack_plant` and :func:`pack_reference` fill the
parameter blocks from the objects of :mod:`rptcal.runtime.plant_params`; the kernels of
:mod:`rptcal.runtime.plant` and :mod:`rptcal.runtime.simulate` read and write the slots.
"""
# A kernel source though it defines no kernel: the kernels that read these slots freeze their
# numbers into machine code, so rptcal.kernel_cache lists this file in _ALWAYS and recompiles them
# when a slot changes here (tests/test_plant_split.py checks that every constant a kernel reads
# lives in a hashed file).

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rptcal.errors import InputError
from rptcal.runtime.lookup import Pack, pack_table2d
from rptcal.runtime.step import EMULATOR_SIZE, ES_SIZE, _friction_table

if TYPE_CHECKING:
    from rptcal.runtime.plant_params import EmulatorRig, HydraulicSetup, SpeedController

__all__ = [
    "PLANT_BASE",
    "PLANT_SIZE",
    "REF_BASE",
    "REF_SIZE",
    "SIM_SIZE",
    "PS_BASE",
    "PS_SIZE",
    "RS_BASE",
    "RS_SIZE",
    "STATE_SIZE",
    "pack_plant",
    "pack_reference",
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
