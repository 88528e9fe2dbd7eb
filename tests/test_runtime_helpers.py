"""Emulator parameters, plants and bundles built from the synthetic rig's ground truth (no tests).

Everything here comes from the *true* models of ``datasets/truth.json`` (the meanline RPT of the
CFD set, the reference rig's friction, inertia and DTC drive), sampled onto the tables of SPEC §5,
so the runtime tests can compare against the truth without running the calibration stages.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from rptcal import hydraulics
from rptcal.dtc import DTCCalibration, DTCErrorMap, build_error_map, invert_error_map
from rptcal.friction import FrictionTable, LinearFriction
from rptcal.io.fragment import make_fragment, write_fragment
from rptcal.io.hdf5tree import Node
from rptcal.rig import Rig
from rptcal.runtime.emulator import EmulatorParams
from rptcal.runtime.plant import EmulatorRig, SpeedController
from rptcal.runtime.scenario import PlantOptions, ProfilePoint, Scenario
from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT
from rptcal.synth.rig_model import ReferenceRig
from rptcal.tables import OperatingPoints, TableSet, build_mode_tables

#: Speeds of the friction tables (the 5.24 rad/s plateau staircase of the synthetic logs) [rad/s]
FRICTION_OMEGA = 5.24 * np.arange(1, 31)
#: DTC-map grid (as the synthetic DTC logs): held speeds [rad/s] and setpoints [N·m]
DTC_OMEGA = np.arange(10.0, 151.0, 10.0)
DTC_TAU = np.arange(-200.0, 201.0, 25.0)


@lru_cache(maxsize=4)
def _tables(cfd_key: str, n_lam: int, dz: float) -> TableSet:
    import json

    model = MeanlineRPT.from_truth(json.loads(cfd_key))
    modes = {}
    for mode in ("pump", "turbine"):
        z0, z1 = ZETA_RANGE[mode]
        zs = np.round(np.arange(z0, z1 + 1e-9, dz), 10)
        lam1, zeta = [], []
        for z in zs:
            lo, hi = model.stability_limits(mode, z)
            lam1.append(np.linspace(lo, hi, n_lam))
            zeta.append(np.full(n_lam, z))
        lam1, zeta = np.concatenate(lam1), np.concatenate(zeta)
        c = model.coefficients(mode, lam1, zeta)
        pts = OperatingPoints(lam1, zeta * lam1, zeta, c["Ch1"], c["Ch2"], c["eta1"], c["eta2"])
        modes[mode] = build_mode_tables(pts, mode=mode).tables
    return TableSet(modes)


def truth_tables(truth: dict, n_lam: int = 15, dz: float = 0.05) -> TableSet:
    """C_h, η tables of both modes sampled from the true meanline model on ζ lines."""
    import json

    return _tables(json.dumps(truth["cfd"], sort_keys=True), n_lam, dz)


def reference_rig(truth: dict) -> ReferenceRig:
    return ReferenceRig.from_truth(truth)


def friction_tables(truth: dict, component: str) -> tuple[FrictionTable, FrictionTable]:
    """True emulator friction of ``im``, ``pmsm`` or ``drivetrain`` on the plateau speeds."""
    rr = reference_rig(truth)
    return tuple(FrictionTable(FRICTION_OMEGA,
                               rr.true_friction("emulator", r, component, FRICTION_OMEGA))
                 for r in (1, 2))


def dtc_maps(truth: dict, reference: str) -> tuple[list[DTCCalibration], list[DTCErrorMap],
                                                   list[Node]]:
    """The true error map on the DTC grid, its inverse (SPEC §4.3) and the /dtc groups."""
    rr = reference_rig(truth)
    cals, emaps, nodes = [], [], []
    T, W = np.meshgrid(DTC_TAU, DTC_OMEGA, indexing="ij")
    for r in (1, 2):
        err = rr.true_dtc_error(r, T, W)
        emap = build_error_map(W.ravel(), T.ravel(), err.ravel(), label=f"runner{r}")
        offset = (rr.true_friction("emulator", r, "im", emap.omega) if reference == "airgap"
                  else np.zeros(emap.omega.size))
        target, table = invert_error_map(emap, offset)
        cals.append(DTCCalibration(emap.omega, target, table))
        emaps.append(DTCErrorMap(emap.omega, emap.tau_set, emap.error))
        nodes.append(Node(attrs={"reference": reference},
                          datasets={"omega": emap.omega, "tau_target": target,
                                    "tau_setpoint": table, "omega_meas": emap.omega,
                                    "tau_set_meas": emap.tau_set, "error": emap.error}))
    return cals, emaps, nodes


def truth_params(truth: dict, mode: str, fallhead: float, *, reference: str | None = "shaft",
                 rig: Rig | None = None) -> EmulatorParams:
    """Emulator parameters from the truth; ``reference`` None means no DTC calibration."""
    rr = reference_rig(truth)
    rig = rig or Rig()
    fa = tuple(LinearFriction(rr.hydraulic[i].friction.alpha, rr.hydraulic[i].friction.beta)
               for i in (0, 1))
    fb = friction_tables(truth, "pmsm" if reference == "shaft" else "drivetrain")
    dtc = (None, None) if reference is None else tuple(dtc_maps(truth, reference)[0])
    return EmulatorParams(rig=rig, mode=mode, fallhead=fallhead, tables=truth_tables(truth)[mode],
                          J_a=(rr.hydraulic[0].inertia, rr.hydraulic[1].inertia),
                          friction_a=fa,
                          J_b=(rr.emulator[0].inertia, rr.emulator[1].inertia),
                          friction_b=fb, dtc=dtc)


def truth_plant(truth: dict, *, reference: str | None = "shaft",
                drive_lag: float = 4e-3) -> EmulatorRig:
    """The emulator rig from the truth: J_b, AF-PMSM friction, the true DTC error map."""
    rr = reference_rig(truth)
    emaps = (None, None) if reference is None else tuple(dtc_maps(truth, "shaft")[1])
    return EmulatorRig(J_b=(rr.emulator[0].inertia, rr.emulator[1].inertia),
                       friction_pmsm=friction_tables(truth, "pmsm"), error_map=emaps,
                       friction_im=friction_tables(truth, "im"), drive_lag=drive_lag)


def short_scenario(mode: str = "pump", **changes) -> Scenario:
    """A 4 s test case: one speed step at 1 s, release at 2.5 s (fast enough for the tests)."""
    if mode == "pump":
        profile = (ProfilePoint(0.0, 120.0, 114.0), ProfilePoint(1.0, 110.0, 104.5))
        fallhead = 5.0
    else:
        profile = (ProfilePoint(0.0, 100.0, 85.0), ProfilePoint(1.0, 90.0, 85.0))
        fallhead = 7.0
    sc = Scenario(mode=mode, fallhead=fallhead, duration=4.0, dt=1e-3, profile=profile,
                  pmsm=(SpeedController(8.0, 150.0, 200.0), SpeedController(20.0, 150.0, 200.0)),
                  release_at=2.5, plant=PlantOptions(encoder_ppr=0, drive_lag=4e-3,
                                                     derivative_filter=0.02))
    return dataclasses.replace(sc, **changes)


SCENARIO_TEXT = """\
mode = "{mode}"
fallhead = {fallhead}
duration = {duration}
dt = 0.001
release_at = {release_at}

[[profile]]
t = 0.0
omega1 = {w1}
omega2 = {w2}

[[profile]]
t = 1.0
omega1 = {w1b}
omega2 = {w2b}

[pmsm1]
kp = 8.0
ki = 150.0
torque_max = 200.0

[pmsm2]
kp = 20.0
ki = 150.0
torque_max = 200.0

[plant]
encoder_ppr = {ppr}
drive_lag = 0.004
derivative_filter = 0.02
"""


def scenario_text(mode: str = "pump", duration: float = 3.0, release_at: float = 2.0,
                  ppr: int = 0) -> str:
    """TOML text of a short scenario."""
    if mode == "pump":
        w = dict(fallhead=5.0, w1=120.0, w2=114.0, w1b=110.0, w2b=104.5)
    else:
        w = dict(fallhead=7.0, w1=100.0, w2=85.0, w1b=90.0, w2b=85.0)
    return SCENARIO_TEXT.format(mode=mode, duration=duration, release_at=release_at, ppr=ppr, **w)


def independent_steady_flow(mode, w1, w2, fallhead, rig, mode_tables) -> float:
    """brentq on the table heads (Table2D lookups, hydraulics.conduit_head_loss)."""
    m = rig.machine

    def balance(q):
        lam1 = hydraulics.tip_speed_ratio(w1, q, m.runner_radius, m.runner_area)
        lam2 = hydraulics.tip_speed_ratio(w2, q, m.runner_radius, m.runner_area)
        h = [hydraulics.head_from_coefficient(rt.Ch(lam, w2 / w1), q, m.runner_area, m.g)
             for rt, lam in ((mode_tables.runner1, lam1), (mode_tables.runner2, lam2))]
        drive = sum(h) - fallhead if mode == "pump" else fallhead - sum(h)
        return drive - float(hydraulics.conduit_head_loss(q, rig))

    # bracket: the flows where both runners are inside the limits (so both lookups are finite)
    ar = m.runner_area * m.runner_radius
    z = w2 / w1
    lo1, hi1 = mode_tables.runner1.Ch.limits(z)
    lo2, hi2 = mode_tables.runner2.Ch.limits(z)
    qs = np.linspace(max(ar * w1 / hi1, ar * w2 / hi2), min(ar * w1 / lo1, ar * w2 / lo2), 400)
    f = np.array([balance(q) for q in qs])
    ok = np.isfinite(f)
    qs, f = qs[ok], f[ok]
    k = int(np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0])
    return brentq(balance, qs[k], qs[k + 1], xtol=1e-14)


def _input(tmp: Path, name: str) -> Path:
    p = tmp / name
    p.write_text("synthetic ground truth, see tests/test_runtime_helpers.py\n")
    return p


def truth_bundle(tmp: Path, truth: dict, reference: str = "shaft") -> Path:
    """A complete bundle whose every group is the truth, built by ``rptcal.bundle.build``."""
    import rptcal.bundle as B

    tmp.mkdir(parents=True, exist_ok=True)
    rr = reference_rig(truth)
    src = _input(tmp, "truth.txt")
    frags = []
    ts = truth_tables(truth)
    frags.append(write_fragment(tmp / "tables.h5", make_fragment("tables", ts.to_tree(), [src])))
    hyd = {}
    for i in (0, 1):
        f = rr.hydraulic[i].friction
        hyd[f"/friction/hydraulic/runner{i + 1}"] = Node(
            attrs={"alpha": f.alpha, "beta": f.beta, "alpha_std": 0.0, "beta_std": 0.0})
    frags.append(write_fragment(tmp / "fh.h5", make_fragment("friction", hyd, [src],
                                                             options={"setup": "hydraulic"})))
    emu = {}
    im, pm = friction_tables(truth, "im"), friction_tables(truth, "pmsm")
    for i in (0, 1):
        emu[f"/friction/emulator/runner{i + 1}"] = Node(datasets={
            "omega_im": im[i].omega, "tau_im": im[i].tau,
            "omega_pmsm": pm[i].omega, "tau_pmsm": pm[i].tau})
    frags.append(write_fragment(tmp / "fe.h5", make_fragment("friction", emu, [src],
                                                             options={"setup": "emulator"})))
    inertia = {}
    for setup, trains in (("hydraulic", rr.hydraulic), ("emulator", rr.emulator)):
        for i in (0, 1):
            inertia[f"/inertia/{setup}/runner{i + 1}"] = Node(
                attrs={"J": float(trains[i].inertia), "J_std": 0.0, "n_tests": 1})
    frags.append(write_fragment(tmp / "inertia.h5", make_fragment("inertia", inertia, [src])))
    nodes = dtc_maps(truth, reference)[2]
    frags.append(write_fragment(tmp / "dtc.h5", make_fragment(
        "dtc", {f"/dtc/runner{r}": nodes[r - 1] for r in (1, 2)}, [src],
        options={"reference": reference})))
    rig = tmp / "rig.toml"
    rig.write_text(Rig().to_toml())
    return B.build(frags, rig, f"truth-{reference}", tmp / "bundles", require_complete=True).path
