"""Plant files of ``rptcal emulate --plant`` (SPEC §7.1): an emulator rig that is not the bundle.

A closed-loop test whose plant is made of the bundle under test cannot show a calibration error:
the emulator's corrections cancel the very parameters the plant is built from. A plant file
describes the emulator rig independently — its true inertia and IM/AF-PMSM split, the friction of
both machines, the drive's true torque response and lag, the AF-PMSM cogging, the encoder and the
torque sensors — and optionally the hydraulic setup the emulation must follow. ``rptcal synth``
writes ``plant.toml`` for its rig; the ``truth.json`` of ``rptcal synth`` is read as well.

::

    format = "rptcal.plant"
    version = 1
    description = "synthetic reference rig, seed 0"
    encoder_ppr = 1024          # both setups' AF-PMSM encoders (quadrature), 0: exact speeds
    pmsm_lag = 0.001            # torque lag of the AF-PMSM drives [s]
    shaft_noise = 0.2           # torque-sensor white noise, std [N·m]
    seed = 0                    # of the sensor noise

    [runner1]
    J_im = 0.90                 # inertia on the IM side of the torque sensor [kg·m²]
    J_pmsm = 0.56               # on the AF-PMSM side [kg·m²]
    drive_lag = 0.004           # the drive's first-order torque lag [s]
    shaft_offset = 0.03         # torque-sensor zero offset [N·m]
    friction_im = { alpha = 4.5e-3, beta = 1.05, gamma = 7e-6 }   # α·ω + β·sign(ω) + γ·ω·|ω|
    friction_pmsm = { omega = [0.0, 50.0, 150.0], tau = [0.87, 1.07, 1.5] }  # or a table
    cogging = { amplitude = 0.6, periods_per_rev = 24, phase = 0.4 }

    [runner1.drive_error]       # steady air-gap torque minus setpoint, e(τ̂, ω) [N·m]
    omega = [...]               # n_omega speeds [rad/s]
    tau_set = [...]             # n_tau setpoints [N·m]
    error = [[...], ...]        # n_tau rows of n_omega values

    [hydraulic.runner1]         # optional: the hydraulic setup (else the bundle's J_a, τ_fa)
    J = 0.51                    # [kg·m²]
    alpha = 0.0257              # [N·m·s]
    beta = 2.49                 # [N·m]

Every error is one line naming the file and the key; unknown keys are errors with the closest
known key suggested.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from rptcal.conventions import RUNNERS
from rptcal.errors import ConfigError, InputError
from rptcal.io.config import (
    number,
    parse_toml,
    read_text,
    reject_unknown,
    require,
    table,
    toml_value,
    whole,
)

__all__ = ["load_plant", "plant_from_dict", "plant_toml", "FRICTION_GRID", "ERROR_GRID_OMEGA",
           "ERROR_GRID_TAU"]

_TOP = ("format", "version", "description", "encoder_ppr", "pmsm_lag", "shaft_noise", "seed",
        "runner1", "runner2", "hydraulic")
_RUNNER = ("J_im", "J_pmsm", "drive_lag", "shaft_offset", "friction_im", "friction_pmsm",
           "cogging", "drive_error")
_COGGING = ("amplitude", "periods_per_rev", "phase")
_ERROR = ("omega", "tau_set", "error")
_HYD = ("J", "alpha", "beta")
#: Speeds at which a friction model α·ω + β·sign(ω) + γ·ω·|ω| is tabulated (odd extension) [rad/s].
FRICTION_GRID = np.linspace(0.0, 250.0, 501)
#: The grid on which ``rptcal synth`` tabulates its drives' estimator error [rad/s], [N·m].
ERROR_GRID_OMEGA = np.linspace(-200.0, 200.0, 161)
ERROR_GRID_TAU = np.linspace(-300.0, 300.0, 61)


def _friction(where: str, key: str, raw: Any):
    from rptcal.friction import FrictionTable

    raw = table(where, key, raw)
    if "omega" in raw or "tau" in raw:
        reject_unknown(where, key, raw.keys(), ("omega", "tau"))
        omega = _array(where, f"{key}.omega", require(where, raw, "omega", key), 1)
        tau = _array(where, f"{key}.tau", require(where, raw, "tau", key), 1)
        try:
            return FrictionTable(omega, tau)
        except InputError as exc:
            raise ConfigError(f"{where}: '{key}': {exc}") from None
    reject_unknown(where, key, raw.keys(), ("alpha", "beta", "gamma"))
    coef = [number(where, f"{key}.{n}", require(where, raw, n, key) if n != "gamma"
                   else raw.get("gamma", 0.0), 0.0, 1e3, "") for n in ("alpha", "beta", "gamma")]
    w = FRICTION_GRID
    tau = coef[0] * w + coef[1] * np.sign(w) + coef[2] * w * np.abs(w)
    tau[0] = coef[1]          # the table starts at the static friction (odd extension below 0)
    return FrictionTable(w, tau)


def _array(where: str, key: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != ndim or arr.size == 0:
        raise ConfigError(f"{where}: '{key}' must be {'a list' if ndim == 1 else 'a list of lists'}"
                          " of numbers")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: '{key}' holds a value that is not a finite number")
    return arr


def _runner(where: str, name: str, raw: Mapping):
    from rptcal.dtc import DTCErrorMap
    from rptcal.runtime.plant_params import Cogging

    reject_unknown(where, name, raw.keys(), _RUNNER)
    j_im = number(where, f"{name}.J_im", require(where, raw, "J_im", name), 0.0, 1e3,
                  "kg·m²", lo_open=True)
    j_pm = number(where, f"{name}.J_pmsm", require(where, raw, "J_pmsm", name), 0.0,
                  1e3, "kg·m²", lo_open=True)
    lag = number(where, f"{name}.drive_lag", require(where, raw, "drive_lag", name),
                 0.0, 1.0, "s")
    offset = number(where, f"{name}.shaft_offset", raw.get("shaft_offset", 0.0), -1e3, 1e3, "N·m")
    f_im = _friction(where, f"{name}.friction_im",
                     require(where, raw, "friction_im", name))
    f_pm = _friction(where, f"{name}.friction_pmsm",
                     require(where, raw, "friction_pmsm", name))
    cog = Cogging()
    if "cogging" in raw:
        c = table(where, f"{name}.cogging", raw["cogging"])
        reject_unknown(where, f"{name}.cogging", c.keys(), _COGGING)
        cog = Cogging(number(where, f"{name}.cogging.amplitude", c.get("amplitude", 0.0), 0.0,
                             1e3, "N·m"),
                      number(where, f"{name}.cogging.periods_per_rev",
                             c.get("periods_per_rev", 0.0), 0.0, 1e4, ""),
                      number(where, f"{name}.cogging.phase", c.get("phase", 0.0), -1e3, 1e3,
                             "rad"))
    emap = None
    if "drive_error" in raw:
        key = f"{name}.drive_error"
        d = table(where, key, raw["drive_error"])
        reject_unknown(where, key, d.keys(), _ERROR)
        omega = _array(where, f"{key}.omega", require(where, d, "omega", key), 1)
        tau = _array(where, f"{key}.tau_set", require(where, d, "tau_set", key), 1)
        err = _array(where, f"{key}.error", require(where, d, "error", key), 2)
        if err.shape != (tau.size, omega.size):
            raise ConfigError(f"{where}: '{key}.error' has shape {err.shape[0]} × {err.shape[1]}, "
                              f"expected {tau.size} × {omega.size} (tau_set × omega)")
        try:
            emap = DTCErrorMap(omega, tau, err)
        except InputError as exc:
            raise ConfigError(f"{where}: '{key}': {exc}") from None
    return dict(J_im=j_im, J_b=j_im + j_pm, lag=lag, offset=offset, f_im=f_im, f_pm=f_pm,
                cogging=cog, emap=emap)


def plant_from_dict(data: Mapping[str, Any], source: str = "<plant>"):
    """Build the emulator-rig plant from a parsed plant file (see the module documentation).

    Parameters
    ----------
    data : mapping
        The parsed TOML.
    source : str
        File name for the messages.

    Returns
    -------
    rptcal.runtime.plant_params.EmulatorRig

    Raises
    ------
    ConfigError
        Unknown or missing key, wrong type or range; one line naming the file and the key.
    """
    from rptcal.friction import LinearFriction
    from rptcal.runtime.plant_params import EmulatorRig, HydraulicSetup

    w = source
    reject_unknown(w, "", data.keys(), _TOP)
    fmt = data.get("format", "rptcal.plant")
    if fmt != "rptcal.plant":
        raise ConfigError(f"{w}: 'format' = {fmt!r}, expected 'rptcal.plant'")
    ppr = whole(w, "encoder_ppr", data.get("encoder_ppr", 1024), 0, 10**7)
    seed = whole(w, "seed", data.get("seed", 0))
    runners = [_runner(w, r, table(w, r, require(w, data, r))) for r in RUNNERS]
    hydraulic = None
    if "hydraulic" in data:
        h = table(w, "hydraulic", data["hydraulic"])
        reject_unknown(w, "hydraulic", h.keys(), RUNNERS)
        J, fa = [], []
        for r in RUNNERS:
            key = f"hydraulic.{r}"
            node = table(w, key, require(w, h, r, "hydraulic"))
            reject_unknown(w, key, node.keys(), _HYD)
            J.append(number(w, f"{key}.J", require(w, node, "J", key), 0.0, 1e3, "kg·m²",
                            lo_open=True))
            fa.append(LinearFriction(
                number(w, f"{key}.alpha", require(w, node, "alpha", key), 0.0, 1e3,
                       "N·m·s"),
                number(w, f"{key}.beta", require(w, node, "beta", key), 0.0, 1e3,
                       "N·m")))
        hydraulic = HydraulicSetup(J_a=(J[0], J[1]), friction_a=(fa[0], fa[1]))
    emaps = tuple(r["emap"] for r in runners)
    try:
        return EmulatorRig(
            J_b=(runners[0]["J_b"], runners[1]["J_b"]),
            friction_pmsm=(runners[0]["f_pm"], runners[1]["f_pm"]),
            error_map=emaps, friction_im=(runners[0]["f_im"], runners[1]["f_im"]),
            drive_lag=runners[0]["lag"], drive_lags=(runners[0]["lag"], runners[1]["lag"]),
            J_im=(runners[0]["J_im"], runners[1]["J_im"]), error_reference="airgap",
            cogging=(runners[0]["cogging"], runners[1]["cogging"]),
            pmsm_lag=number(w, "pmsm_lag", data.get("pmsm_lag", 0.0), 0.0, 1.0, "s"),
            shaft_noise=number(w, "shaft_noise", data.get("shaft_noise", 0.0), 0.0, 1e3, "N·m"),
            shaft_offset=(runners[0]["offset"], runners[1]["offset"]),
            encoder_ppr=int(ppr), hydraulic=hydraulic, source=source, seed=int(seed))
    except InputError as exc:
        raise ConfigError(f"{w}: {exc}") from None


def _truth_to_dict(truth: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A plant-file dict from the ``truth.json`` of ``rptcal synth``."""
    from rptcal.synth.rig_model import ReferenceRig

    try:
        rr = ReferenceRig.from_truth(dict(truth))
    except ConfigError as exc:
        raise ConfigError(f"{source}: not a truth.json of rptcal synth ({exc})") from None
    meas = truth.get("measurement", {}) if isinstance(truth, Mapping) else {}
    offsets = (meas.get("torque_offsets") or {}).get("emulator") or {}
    return plant_dict(rr, encoder_ppr=int(meas.get("encoder_ppr", 1024)),
                      shaft_noise=float(meas.get("torque_noise_std", 0.0)),
                      offsets=(float(offsets.get("runner1", 0.0)),
                               float(offsets.get("runner2", 0.0))),
                      seed=int(truth.get("seed", 0)) if isinstance(truth.get("seed", 0), int)
                      else 0, description=f"from {os.path.basename(source)}")


def plant_dict(rr, *, encoder_ppr: int, shaft_noise: float, offsets: tuple[float, float],
               seed: int, description: str) -> dict[str, Any]:
    """The plant-file dict of a synthetic reference rig (:class:`rptcal.synth.rig_model.
    ReferenceRig`): its true emulator drivetrains, drives and hydraulic setup."""
    w = ERROR_GRID_OMEGA
    tau = ERROR_GRID_TAU
    d: dict[str, Any] = {"format": "rptcal.plant", "version": 1, "description": description,
                         "encoder_ppr": int(encoder_ppr), "pmsm_lag": float(rr.pmsm_torque_lag),
                         "shaft_noise": float(shaft_noise), "seed": int(seed)}
    hyd = {}
    for i, (tr, ha) in enumerate(zip(rr.emulator, rr.hydraulic, strict=True)):
        err = tr.drive.estimator_error(tau[:, None], w[None, :])
        d[f"runner{i + 1}"] = {
            "J_im": float(tr.inertia_im), "J_pmsm": float(tr.inertia_pmsm),
            "drive_lag": float(tr.drive.lag), "shaft_offset": float(offsets[i]),
            "friction_im": tr.friction_im.to_dict(), "friction_pmsm": tr.friction_pmsm.to_dict(),
            "cogging": tr.cogging.to_dict(),
            "drive_error": {"omega": w.tolist(), "tau_set": tau.tolist(),
                            "error": np.round(err, 9).tolist()},
        }
        hyd[f"runner{i + 1}"] = {"J": float(ha.inertia), "alpha": float(ha.friction.alpha),
                                 "beta": float(ha.friction.beta)}
    d["hydraulic"] = hyd
    return d


def plant_toml(d: Mapping[str, Any]) -> str:
    """A plant-file dict as TOML text (the layout of the module documentation)."""
    lines = ["# rptcal plant file: the emulator rig for `rptcal emulate --plant` (docs/formats.md)",
             "# Units: kg·m², s, N·m, rad/s; friction α·ω + β·sign(ω) + γ·ω·|ω| [N·m];",
             "# drive_error: steady air-gap torque minus setpoint e(tau_set, omega) [N·m]."]
    for k, v in d.items():
        if not isinstance(v, Mapping):
            lines.append(f"{k} = {toml_value(v)}")
    for k in RUNNERS:
        if k not in d:
            continue
        lines.append("")
        lines.append(f"[{k}]")
        sub = d[k]
        for kk, vv in sub.items():
            if kk != "drive_error":
                lines.append(f"{kk} = {toml_value(vv)}")
        if "drive_error" in sub:
            lines.append("")
            lines.append(f"[{k}.drive_error]")
            de = sub["drive_error"]
            lines.append(f"omega = {toml_value(list(de['omega']))}")
            lines.append(f"tau_set = {toml_value(list(de['tau_set']))}")
            lines.append("error = [")
            for row in de["error"]:
                lines.append(f"  {toml_value(list(row))},")
            lines.append("]")
    if "hydraulic" in d:
        for r, node in d["hydraulic"].items():
            lines.append("")
            lines.append(f"[hydraulic.{r}]")
            for kk, vv in node.items():
                lines.append(f"{kk} = {toml_value(vv)}")
    return "\n".join(lines) + "\n"


def load_plant(path: str | os.PathLike):
    """Read a plant file: TOML (:func:`plant_from_dict`) or the ``truth.json`` of ``rptcal synth``.

    Parameters
    ----------
    path : path
        The file (``.toml`` or ``.json``).

    Returns
    -------
    rptcal.runtime.plant_params.EmulatorRig

    Raises
    ------
    ConfigError
        Missing or unreadable file, syntax error, or an invalid plant (one line naming the file
        and the key).
    """
    name, text = read_text(path, "a plant file")
    if name.lower().endswith(".json"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{name}: JSON syntax error: {exc}") from None
        if not isinstance(data, dict) or "rig_model" not in data:
            raise ConfigError(f"{name}: a .json plant must be the truth.json of rptcal synth "
                              "(no 'rig_model')")
        data = _truth_to_dict(data, name)
    else:
        data = parse_toml(text, name)
    return plant_from_dict(data, source=name)
