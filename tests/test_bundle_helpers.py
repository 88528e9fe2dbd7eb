"""Small, physically plausible stage fragments for the bundle tests (no tests in this module).

Each factory writes tiny input files (for the provenance) and a fragment with the layout of the
stage it stands for (SPEC §5, the stage engineers' fragment layout).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rptcal.io.fragment import make_fragment, write_fragment
from rptcal.io.hdf5tree import Node
from rptcal.rig import Rig

RIG_TEXT = Rig().to_toml()


def write_rig(tmp: Path, name: str = "rig.toml", text: str = RIG_TEXT) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def _input(tmp: Path, name: str, content: str) -> Path:
    p = tmp / name
    p.write_text(content)
    return p


def table_node(shift: float = 0.0) -> Node:
    """A 3-line (ζ) × 8-point (λ) table with NaN outside each line's measured λ range."""
    lam = np.linspace(0.5, 3.0, 8)
    zeta = np.array([0.8, 0.9, 1.0])
    lo = np.array([0.5, 0.5 + 2.5 / 7, 0.5])
    hi = np.array([3.0 - 2.5 / 7, 3.0, 3.0])
    L, Z = np.meshgrid(lam, zeta)
    ch = 4.0 - 1.2 * L + 0.5 * Z + shift
    eta = 0.9 - 0.08 * (L - 1.8) ** 2 - 0.1 * (Z - 0.9) ** 2
    outside = (L < lo[:, None] - 1e-12) | (L > hi[:, None] + 1e-12)
    ch[outside] = np.nan
    eta[outside] = np.nan
    return Node(attrs={"n_runs": 24, "fit_rmse_Ch": 0.01},
                datasets={"lambda": lam, "zeta": zeta, "Ch": ch, "eta": eta,
                          "lambda_min": lo, "lambda_max": hi})


def tables_fragment(tmp: Path, name: str = "tables.h5", shift: float = 0.0,
                    modes=("pump", "turbine")) -> Path:
    cfd = _input(tmp, f"cfd_{name}.csv", f"mode,lambda1\npump,{1.0 + shift}\n")
    groups = {f"/tables/{m}/runner{r}": table_node(shift + 0.1 * r)
              for m in modes for r in (1, 2)}
    frag = make_fragment("tables", groups, [cfd], options={"rig": "rig.toml"},
                         command=f"rptcal build-tables {cfd.name}")
    return write_fragment(tmp / name, frag)


def friction_hydraulic_fragment(tmp: Path, name: str = "fric_hyd.h5",
                                alpha=(2.57e-2, 3.07e-2), beta=(2.49, 3.59)) -> Path:
    log = _input(tmp, f"log_{name}.csv", "t,omega1,tau1\n0,1,2\n")
    groups = {}
    for r in (1, 2):
        w = np.array([10.0, 20.0, 30.0, 40.0])
        groups[f"/friction/hydraulic/runner{r}"] = Node(
            attrs={"alpha": alpha[r - 1], "beta": beta[r - 1], "alpha_std": 1e-4,
                   "beta_std": 0.01, "n_plateaus": 4, "setup": "hydraulic"},
            datasets={"plateau_omega": w, "plateau_tau": alpha[r - 1] * w + beta[r - 1]})
    frag = make_fragment("friction", groups, [log], options={"setup": "hydraulic"})
    return write_fragment(tmp / name, frag)


def machine_table(component: str, runner: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A machine friction table (eq. 10 values at plateau speeds) and its α, β."""
    if component == "im":
        w = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
        a, b = 1.01e-2 * runner, 1.0
    else:
        w = np.array([12.0, 24.0, 36.0, 48.0])
        a, b = 0.5e-2, 0.86 * runner
    return w, a * w + b, a, b


def friction_emulator_fragment(tmp: Path, components=("im",), name: str | None = None,
                               runners=(1, 2)) -> Path:
    name = name or f"fric_emu_{'_'.join(components)}.h5"
    log = _input(tmp, f"log_{name}.csv", "t,omega1,tau1\n0,1,2\n")
    groups = {}
    for r in runners:
        node = Node()
        for c in components:
            w, t, a, b = machine_table(c, r)
            node.datasets[f"omega_{c}"] = w
            node.datasets[f"tau_{c}"] = t
            node.attrs[f"alpha_{c}"] = a
            node.attrs[f"beta_{c}"] = b
            node.attrs[f"n_plateaus_{c}"] = int(w.size)
        if set(components) == {"im", "pmsm"}:
            from rptcal.friction import drivetrain_table

            w, t = drivetrain_table(node.datasets["omega_im"], node.datasets["tau_im"],
                                    node.datasets["omega_pmsm"], node.datasets["tau_pmsm"])
            node.datasets["omega"], node.datasets["tau"] = w, t
            node.attrs["alpha"], node.attrs["beta"] = 0.02, 1.9
        groups[f"/friction/emulator/runner{r}"] = node
    frag = make_fragment("friction", groups, [log],
                         options={"setup": "emulator", "component": ",".join(components)})
    return write_fragment(tmp / name, frag)


def inertia_fragment(tmp: Path, name: str = "inertia.h5", J=(1.46, 1.46), setups=("hydraulic",
                     "emulator")) -> Path:
    log = _input(tmp, f"coast_{name}.csv", "t,omega1\n0,100\n")
    groups = {}
    for s in setups:
        for r in (1, 2):
            j = J[r - 1] if s == "emulator" else (0.51, 1.08)[r - 1]
            groups[f"/inertia/{s}/runner{r}"] = Node(
                attrs={"J": j, "J_std": 0.01, "n_tests": 3},
                datasets={"J_fit": np.array([j - 0.01, j, j + 0.01])})
    frag = make_fragment("inertia", groups, [log], options={"setup": list(setups)})
    return write_fragment(tmp / name, frag)


def dtc_node(reference: str = "shaft") -> Node:
    omega = np.array([20.0, 60.0, 100.0, 140.0])
    tau = np.array([-200.0, -100.0, 0.0, 100.0, 200.0])
    T, W = np.meshgrid(tau, omega, indexing="ij")
    err = 0.5 + 0.01 * W + 0.002 * T
    return Node(attrs={"reference": reference, "raw_rmse": 1.2, "calibrated_rmse": 0.05},
                datasets={"omega": omega, "tau_target": tau, "tau_setpoint": T - err,
                          "omega_meas": omega, "tau_set_meas": tau, "error": err})


def dtc_fragment(tmp: Path, reference: str = "shaft", name: str | None = None) -> Path:
    name = name or f"dtc_{reference}.h5"
    log = _input(tmp, f"dtc_{name}.csv", "t,omega1,tau_set1,tau1\n0,1,2,3\n")
    groups = {f"/dtc/runner{r}": dtc_node(reference) for r in (1, 2)}
    frag = make_fragment("dtc", groups, [log], options={"reference": reference})
    return write_fragment(tmp / name, frag)


def all_fragments(tmp: Path, reference: str = "shaft") -> list[Path]:
    """Fragments for a complete bundle (IM and AF-PMSM friction in separate fragments)."""
    return [tables_fragment(tmp), friction_hydraulic_fragment(tmp),
            friction_emulator_fragment(tmp, ("im",)), friction_emulator_fragment(tmp, ("pmsm",)),
            inertia_fragment(tmp), dtc_fragment(tmp, reference)]
