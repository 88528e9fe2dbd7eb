"""The closed loop offline (SPEC §6): emulator + emulator-rig plant, beside the hydraulic setup.

Each sample k (t = k·Δt) of :func:`closed_loop`:

1. the encoders of the emulator rig give the measured speeds (:func:`rptcal.runtime.plant.
   plant_measure`);
2. the emulator (the same kernel as :meth:`rptcal.runtime.emulator.Emulator.step`) turns them
   into the setpoints τ̂*;
3. the AF-PMSM PI controllers of the emulator rig give τ_m for the speed references;
4. the same for the hydraulic-setup reference model (its own encoders and controllers, same gains);
5. the row k is recorded;
6. both models advance over the sample with their inputs held (the project's one integrator).

At ``trip_at`` both setups' AF-PMSM torques drop to zero while the water keeps acting (pump trip,
load rejection); the emulator is not told (a real emulator does not know of a grid fault).
At ``release_at`` the emulator zeroes τ_h, both setups' AF-PMSMs zero τ_m and the reference
model zeroes its τ_h (the coast-down of the paper's Fig. 9 at 15 s).

The run starts in steady state at the first profile point: the flow at its quasi-static value,
the drive torques and the PI integrators at the values that hold the speeds (a bumpless start).
The loop is a kernel (compiled with numba when present), run in chunks for a progress display.
"""

from __future__ import annotations

import math
import time

import numpy as np

from rptcal.console import Progress, is_quiet
from rptcal.errors import ComputationError
from rptcal.integrator import kernel, kernel_backend, kernel_buffer
from rptcal.runtime.conduit import C_WATER_INERTIA, CON_BASE
from rptcal.runtime.correction import friction_table_torque, linear_friction
from rptcal.runtime.lookup import Pack
from rptcal.runtime.params import EmulatorParams
from rptcal.runtime.plant import (
    _rig_torques,
    drive_response,
    plant_advance,
    plant_angles,
    plant_control,
    plant_measure,
    reference_advance,
    reference_control,
    reference_measure,
)
from rptcal.runtime.plant_layout import (
    PL_DT,
    PL_ERR1,
    PL_ERR2,
    PL_FP1,
    PL_FP2,
    PL_HAVE,
    PL_IM1,
    PL_IM2,
    PL_QUANTUM,
    PL_SEED,
    PL_TMAX1,
    PL_TMAX2,
    PLANT_BASE,
    PS_BASE,
    PS_C1,
    PS_C2,
    PS_I1,
    PS_I2,
    PS_RELEASED,
    PS_RNG,
    PS_SH1,
    PS_SH2,
    PS_TM1,
    PS_TM2,
    PS_TMA1,
    PS_TMA2,
    PS_TRIPPED,
    PS_TS1,
    PS_TS2,
    PS_TT1,
    PS_TT2,
    PS_X,
    REF_BASE,
    RF_ALPHA1,
    RF_ALPHA2,
    RF_BETA1,
    RF_BETA2,
    RS_BASE,
    RS_C1,
    RS_C2,
    RS_I1,
    RS_I2,
    RS_QGUESS,
    RS_RELEASED,
    RS_TH1,
    RS_TH2,
    RS_TM1,
    RS_TM2,
    RS_TMA1,
    RS_TMA2,
    RS_TRIPPED,
    RS_X,
    SIM_SIZE,
    STATE_SIZE,
    pack_plant,
    pack_reference,
)
from rptcal.runtime.plant_params import EmulatorRig, HydraulicSetup
from rptcal.runtime.rpt import _flow_limits, operating_point
from rptcal.runtime.run import RUN_COLUMNS, Run
from rptcal.runtime.scenario import Scenario
from rptcal.runtime.step import (
    HAVE_SHAFT1,
    HAVE_SHAFT2,
    HAVE_THETA1,
    HAVE_THETA2,
    S_Q,
    S_RELEASED,
    emulator_step,
    emulator_step_measured,
    pack_emulator,
    reset_emulator_state,
)

__all__ = ["COLUMNS", "LoopSetup", "closed_loop", "closed_loop_init", "finish_loop", "prepare_loop",
           "run_loop", "simulate"]

#: Column order of the loop's output buffer: SPEC §6's columns, then the sensor torques.
COLUMNS = RUN_COLUMNS + ("tau1", "tau2", "tau_h1_ref_model", "tau_h2_ref_model",
                         "tau_m1_ref_model", "tau_m2_ref_model", "extrapolated")
NCOL = len(COLUMNS)
_CHUNK = 2000


@kernel
def _clamp(x, lim):
    """``x`` clamped to ±``lim``."""
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@kernel
def closed_loop_init(P, S, omega1, omega2):
    """Put the plant and the reference model in steady state at the start speeds.

    The emulator state must be reset (bumpless) at these speeds first; one emulator step then
    gives its steady setpoints. Returns those setpoints.
    """
    b = PLANT_BASE
    dt = P[b + PL_DT]
    q = P[b + PL_QUANTUM]
    x = PS_BASE + PS_X
    S[x] = 0.0
    S[x + 1] = omega1
    S[x + 2] = 0.0
    S[x + 3] = omega2
    if q > 0.0:
        S[PS_BASE + PS_C1] = math.floor(-omega1 * dt / q)
        S[PS_BASE + PS_C2] = math.floor(-omega2 * dt / q)
        S[RS_BASE + RS_C1] = math.floor(-omega1 * dt / q)
        S[RS_BASE + RS_C2] = math.floor(-omega2 * dt / q)
    S[PS_BASE + PS_RNG] = P[b + PL_SEED]
    r = emulator_step(P, S, omega1, omega2)
    ts1 = drive_response(P, int(P[b + PL_ERR1]), int(P[b + PL_IM1]), r[0], omega1)
    ts2 = drive_response(P, int(P[b + PL_ERR2]), int(P[b + PL_IM2]), r[1], omega2)
    S[PS_BASE + PS_TS1] = ts1
    S[PS_BASE + PS_TT1] = ts1
    S[PS_BASE + PS_TS2] = ts2
    S[PS_BASE + PS_TT2] = ts2
    # τ_m = τ_drive − τ_f,IM − τ_f,PMSM holds the speed; the PI integrator is u = −τ_m at zero error
    d1, tm_unused1, pm1, im1 = _rig_torques(P, S, 0, 0.0, omega1, 0)
    d2, tm_unused2, pm2, im2 = _rig_torques(P, S, 0, 0.0, omega2, 1)
    tm1 = _clamp(ts1 - im1 - friction_table_torque(P, int(P[b + PL_FP1]), omega1),
                 P[b + PL_TMAX1])
    tm2 = _clamp(ts2 - im2 - friction_table_torque(P, int(P[b + PL_FP2]), omega2),
                 P[b + PL_TMAX2])
    S[PS_BASE + PS_I1] = -tm1
    S[PS_BASE + PS_I2] = -tm2
    S[PS_BASE + PS_TM1] = tm1
    S[PS_BASE + PS_TM2] = tm2
    S[PS_BASE + PS_TMA1] = tm1
    S[PS_BASE + PS_TMA2] = tm2
    # the hydraulic setup: same flow, τ_m = τ_h − τ_fa
    y = RS_BASE + RS_X
    flow = S[S_Q]
    S[y] = 0.0
    S[y + 1] = omega1
    S[y + 2] = 0.0
    S[y + 3] = omega2
    S[y + 4] = flow
    S[RS_BASE + RS_QGUESS] = flow
    op = operating_point(P, flow, omega1, omega2)
    rb = REF_BASE
    rm1 = _clamp(op[9] - linear_friction(P[rb + RF_ALPHA1], P[rb + RF_BETA1], omega1),
                 P[b + PL_TMAX1])
    rm2 = _clamp(op[10] - linear_friction(P[rb + RF_ALPHA2], P[rb + RF_BETA2], omega2),
                 P[b + PL_TMAX2])
    S[RS_BASE + RS_I1] = -rm1
    S[RS_BASE + RS_I2] = -rm2
    S[RS_BASE + RS_TM1] = rm1
    S[RS_BASE + RS_TM2] = rm2
    S[RS_BASE + RS_TMA1] = rm1
    S[RS_BASE + RS_TMA2] = rm2
    return r[0], r[1]


@kernel
def closed_loop(P, S, ref1, ref2, extra, k0, k1, release_step, trip_step, out):
    """Run samples k0 … k1 − 1 of the closed loop, writing rows into ``out``.

    Parameters
    ----------
    P, S : buffer
        Closed-loop parameter and state buffers.
    ref1, ref2 : buffer
        Speed references per sample [rad/s].
    extra : buffer
        Torque added to both AF-PMSMs of both setups per sample (a test excitation) [N·m].
    k0, k1 : int
        First and one-past-last sample.
    release_step : int
        Sample of the release (−1: none).
    trip_step : int
        Sample of the trip: the AF-PMSM torques of both setups zero from there on (−1: none).
    out : buffer
        Flat output of all the run's samples, column-major: :data:`NCOL` columns (order
        :data:`COLUMNS`) of ``len(out) // NCOL`` samples each, so that the run's columns are
        views of it (:func:`finish_loop`).
    """
    dt = P[PLANT_BASE + PL_DT]
    have = int(P[PLANT_BASE + PL_HAVE])
    water = P[CON_BASE + C_WATER_INERTIA] > 0.5
    m = len(out) // NCOL                # samples: column c of sample k is out[k + c·m]
    for k in range(k0, k1):
        t = k * dt
        if k == release_step:
            S[S_RELEASED] = 1.0
            S[PS_BASE + PS_RELEASED] = 1.0
            S[RS_BASE + RS_RELEASED] = 1.0
        if k == trip_step:
            S[PS_BASE + PS_TRIPPED] = 1.0
            S[RS_BASE + RS_TRIPPED] = 1.0
        wm1, wm2 = plant_measure(P, S)
        th1, th2 = plant_angles(P, S)
        r = emulator_step_measured(P, S, wm1, wm2, S[PS_BASE + PS_SH1], S[PS_BASE + PS_SH2],
                                   th1, th2, have)
        tm1, tm2 = plant_control(P, S, ref1[k], ref2[k], extra[k])
        reference_measure(P, S)
        rm1, rm2 = reference_control(P, S, ref1[k], ref2[k], extra[k])
        x = PS_BASE + PS_X
        y = RS_BASE + RS_X
        out[k] = t
        out[k + 1 * m] = ref1[k]
        out[k + 2 * m] = ref2[k]
        out[k + 3 * m] = S[x + 1]
        out[k + 4 * m] = S[x + 3]
        out[k + 5 * m] = r[16]
        out[k + 6 * m] = r[17]
        out[k + 7 * m] = r[2]               # Q
        out[k + 8 * m] = r[3]               # lambda1
        out[k + 9 * m] = r[4]               # lambda2
        out[k + 10 * m] = r[5]              # zeta
        out[k + 11 * m] = r[6]              # Ch1
        out[k + 12 * m] = r[7]              # Ch2
        out[k + 13 * m] = r[8]              # eta1
        out[k + 14 * m] = r[9]              # eta2
        out[k + 15 * m] = r[10]             # h1
        out[k + 16 * m] = r[11]             # h2
        out[k + 17 * m] = r[12]             # tau_h1
        out[k + 18 * m] = r[13]             # tau_h2
        out[k + 19 * m] = r[14]             # tau_r1
        out[k + 20 * m] = r[15]             # tau_r2
        out[k + 21 * m] = r[0]
        out[k + 22 * m] = r[1]
        out[k + 23 * m] = tm1
        out[k + 24 * m] = tm2
        out[k + 25 * m] = r[19]
        out[k + 26 * m] = S[y + 1]
        out[k + 27 * m] = S[y + 3]
        out[k + 28 * m] = S[y + 4]
        out[k + 29 * m] = S[PS_BASE + PS_SH1]
        out[k + 30 * m] = S[PS_BASE + PS_SH2]
        released = S[RS_BASE + RS_RELEASED] > 0.5
        out[k + 33 * m] = rm1
        out[k + 34 * m] = rm2
        out[k + 35 * m] = 1.0 if r[20] else 0.0
        if not water:    # the quasi-static flow: τ_h at the state's own flow
            opr = operating_point(P, S[y + 4], S[y + 1], S[y + 3])
            out[k + 31 * m] = 0.0 if released else opr[9]
            out[k + 32 * m] = 0.0 if released else opr[10]
        plant_advance(P, S, t, r[0], r[1])
        reference_advance(P, S, t)
        if water:        # τ_h of the state the row shows: the first RK4 stage of the advance
            out[k + 31 * m] = 0.0 if released else S[RS_BASE + RS_TH1]
            out[k + 32 * m] = 0.0 if released else S[RS_BASE + RS_TH2]


class LoopSetup:
    """A closed-loop run made ready by :func:`prepare_loop`: its buffers and what the
    :class:`Run` needs; :func:`run_loop` (or a batch, :mod:`rptcal.runtime.batch`) advances it,
    :func:`finish_loop` turns it into the :class:`Run`.

    Attributes
    ----------
    P, S : buffer
        Closed-loop parameter and state buffers (the state in steady state at the start).
    ref1, ref2, extra : buffer
        Speed references [rad/s] and the torque excitation [N·m] per sample.
    out : buffer
        Flat output, column-major: :data:`NCOL` columns of ``n`` samples.
    n : int
        Samples.
    dt : float
        Sample time [s].
    release_step, trip_step : int
        Samples of the release and the trip (−1: none).
    """

    __slots__ = ("scenario", "params", "plant", "options", "hydraulic", "P", "S", "ref1", "ref2",
                 "extra", "out", "n", "dt", "release_step", "trip_step", "excitation")

    def __init__(self, **values) -> None:
        for k, v in values.items():
            setattr(self, k, v)


#: Entries of a packing cache (:func:`prepare_loop`) before it is cleared.
_PACK_CACHE_SIZE = 32


def _packed(scenario: Scenario, params: EmulatorParams, plant: EmulatorRig, options, hydraulic,
            ppr: int, have: int, cache: dict | None):
    """The closed-loop parameter buffer; with ``cache``, the emulator's part (tables, observer
    design) is packed once per ``params`` object and options, the whole buffer once per plant,
    controllers and sample time as well (the cache keeps the objects whose ids it is keyed by,
    so an id is not reused while its entry lives)."""
    if cache is None:
        pack = Pack(SIM_SIZE)
        pack_emulator(pack, params, options)
        pack_plant(pack, plant, scenario.pmsm, scenario.dt, ppr, have=have)
        pack_reference(pack, hydraulic)
        return pack.buffer()
    if len(cache) > _PACK_CACHE_SIZE:
        cache.clear()
    ekey = ("emulator", id(params), options)
    hit = cache.get(ekey)
    if hit is None:
        pack = Pack(SIM_SIZE)
        pack_emulator(pack, params, options)
        cache[ekey] = hit = (params, pack.values())
    key = ("closed_loop", id(params), options, id(plant), id(plant.hydraulic), scenario.pmsm,
           float(scenario.dt), int(ppr), int(have))
    full = cache.get(key)
    if full is None:
        pack = Pack.of(hit[1])
        pack_plant(pack, plant, scenario.pmsm, scenario.dt, ppr, have=have)
        pack_reference(pack, hydraulic)
        cache[key] = full = (params, plant, pack.values())
    return kernel_buffer(full[2].copy())   # a run never writes into the cached values


def prepare_loop(scenario: Scenario, params: EmulatorParams, plant: EmulatorRig, *,
                 pack_cache: dict | None = None) -> LoopSetup:
    """Check a scenario, pack the closed loop's buffers and start it in steady state.

    Parameters
    ----------
    scenario, params, plant
        As for :func:`simulate`.
    pack_cache : dict, optional
        A cache of packed parameter buffers owned by the caller (a sweep worker): the emulator's
        part is then packed once per ``params`` object and set of options, the plant's once per
        plant object, controllers and sample time (the same numbers as packing afresh; the
        objects must not be changed while the cache lives).

    Returns
    -------
    LoopSetup

    Raises
    ------
    ComputationError
        As :func:`simulate`.
    """
    if (params.mode, params.fallhead) != (scenario.mode, scenario.fallhead):
        raise ComputationError(f"{scenario.source}: the emulator parameters are for "
                               f"{params.mode} mode at {params.fallhead:g} m, the scenario is "
                               f"{scenario.mode} mode at {scenario.fallhead:g} m")
    scenario.check_rig(params.rig)
    w10, w20 = scenario.profile[0].omega1, scenario.profile[0].omega2

    ppr = plant.encoder_ppr if plant.encoder_ppr is not None else scenario.plant.encoder_ppr
    options = scenario.emulator_options(ppr)
    hydraulic = plant.hydraulic or HydraulicSetup(params.J_a, params.friction_a)
    have = HAVE_THETA1 | HAVE_THETA2
    if options.use_shaft_torque:
        have |= HAVE_SHAFT1 | HAVE_SHAFT2
    P = _packed(scenario, params, plant, options, hydraulic, ppr, have, pack_cache)
    S = kernel_buffer(np.zeros(STATE_SIZE))
    # the start check: the emulator's own steady flow (its buffer holds the hydraulic block of
    # HydraulicSystem, so the check and the run see one model)
    if not reset_emulator_state(P, S, w10, w20, bumpless=True):
        lo, hi = _flow_limits(P, float(w10), float(w20))
        raise ComputationError(
            f"{scenario.source}: 'profile[1]' (omega1 = {w10:g}, omega2 = {w20:g} rad/s) has no "
            f"steady flow inside the stability limits at fallhead {scenario.fallhead:g} m in "
            f"{scenario.mode} mode (flow range inside the limits {float(lo):.4g} to "
            f"{float(hi):.4g} m³/s); choose other speeds or another fallhead")
    closed_loop_init(P, S, float(w10), float(w20))

    n = scenario.n_steps
    t = scenario.time()
    r1, r2 = scenario.reference(t)
    torque_exc, speed_exc = scenario.excitation_signals(t)
    ref1, ref2 = kernel_buffer(r1 + speed_exc), kernel_buffer(r2 + speed_exc)
    extra = kernel_buffer(torque_exc)
    out = kernel_buffer(np.zeros(n * NCOL))
    release_step = -1
    if scenario.release_at is not None:
        release_step = int(np.searchsorted(t, scenario.release_at - 1e-9 * scenario.dt))

    trip_step = -1
    if scenario.trip_at is not None:
        trip_step = int(np.searchsorted(t, scenario.trip_at - 1e-9 * scenario.dt))
    return LoopSetup(scenario=scenario, params=params, plant=plant, options=options,
                     hydraulic=hydraulic, P=P, S=S, ref1=ref1, ref2=ref2, extra=extra, out=out,
                     n=n, dt=float(scenario.dt), release_step=release_step, trip_step=trip_step,
                     excitation=np.asarray(torque_exc + speed_exc, dtype=float))


def run_loop(setup: LoopSetup, *, progress: bool = False) -> float:
    """Run all samples of a prepared closed loop (in chunks where progress is shown).

    Parameters
    ----------
    setup : LoopSetup
        From :func:`prepare_loop`.
    progress : bool
        Show progress on stderr.

    Returns
    -------
    float
        Wall time in the kernel [s].
    """
    s = setup
    n = s.n
    closed_loop(s.P, s.S, s.ref1, s.ref2, s.extra, 0, 0, s.release_step, s.trip_step,
                s.out)   # compile, untimed
    wall = 0.0
    shown = progress and not is_quiet()
    bar = Progress(f"emulate {s.scenario.mode}", n) if shown else None
    # without a progress display, one call: each return into Python takes the GIL back, which
    # waits for the switch interval (5 ms) when another thread holds it (rptcal.lazy.import_ahead)
    chunk = _CHUNK if shown else max(1, n)
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        start = time.perf_counter()
        closed_loop(s.P, s.S, s.ref1, s.ref2, s.extra, k0, k1, s.release_step, s.trip_step,
                    s.out)
        wall += time.perf_counter() - start
        if bar is not None:
            bar.advance(k1 - k0)
    if bar is not None:
        bar.close()
    return wall


def finish_loop(setup: LoopSetup, wall: float) -> Run:
    """The :class:`Run` of a closed loop whose samples have all been run.

    Parameters
    ----------
    setup : LoopSetup
        The advanced loop.
    wall : float
        Wall time of the simulation [s].

    Returns
    -------
    Run
        Its columns are views of the column-major output buffer (no copy).
    """
    s = setup
    scenario, params, options = s.scenario, s.params, s.options
    columns = np.asarray(s.out, dtype=float).reshape(NCOL, s.n)     # column-major: views
    data = {name: columns[i] for i, name in enumerate(COLUMNS)}
    data["fault"] = data["fault"].astype(np.int64)
    data["extrapolated"] = data["extrapolated"].astype(np.int64)
    data["excitation"] = s.excitation
    return Run(data, release_at=scenario.release_at, steady_windows=scenario.steady_windows(),
               J_a=s.hydraulic.J_a, friction_a=s.hydraulic.friction_a, wall_time=wall,
               backend=kernel_backend(),
               meta={"scenario": scenario.to_dict(), "source": scenario.source,
                     "plant": s.plant.source, "estimator": options.estimator,
                     "trip_at": scenario.trip_at,
                     "shaft_torque_used": bool(options.use_shaft_torque and all(
                         j is not None for j in params.J_im)),
                     "excitation": None if scenario.excitation is None else
                     dict(scenario.excitation.__dict__)})


def simulate(scenario: Scenario, params: EmulatorParams, plant: EmulatorRig, *,
             progress: bool = True, pack_cache: dict | None = None) -> Run:
    """Run a scenario in closed loop against the emulator-rig plant and the hydraulic setup.

    :func:`prepare_loop`, :func:`run_loop`, :func:`finish_loop` in turn.

    Parameters
    ----------
    scenario : Scenario
        The test case (mode and fallhead must match ``params``).
    params : EmulatorParams
        The emulator's parameters (the hydraulic setup's J_a, τ_fa are taken from them too).
    plant : EmulatorRig
        The emulator-rig plant.
    progress : bool
        Show progress on stderr.
    pack_cache : dict, optional
        A cache of packed buffers for a series of runs (see :func:`prepare_loop`).

    Returns
    -------
    Run

    Raises
    ------
    ComputationError
        The start point has no steady flow inside the stability limits (the run could not start
        in steady state), naming the scenario file.
    """
    setup = prepare_loop(scenario, params, plant, pack_cache=pack_cache)
    return finish_loop(setup, run_loop(setup, progress=progress))
