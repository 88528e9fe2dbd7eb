"""The report's table of identified parameters (friction eq. 10, inertia eq. 11), against the
ground truth of synthetic data (``truth.json`` of ``rptcal synth``) when given."""

from __future__ import annotations

import os
from typing import Any

from rptcal.bundle.layout import friction_group, inertia_group
from rptcal.errors import InputError
from rptcal.report import html as H

__all__ = ["check_truth", "parameter_rows"]


def _truth_value(truth: dict | None, *keys: str) -> float | None:
    node: Any = truth
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return None
        node = node[k]
    return float(node) if isinstance(node, (int, float)) else None


def _truth_keys(bundle) -> list[tuple[str, ...]]:
    """The keys of ``truth.json`` the parameter table compares the bundle's groups with."""
    keys: list[tuple[str, ...]] = []
    for setup in ("hydraulic", "emulator"):
        for r in (1, 2):
            g = bundle.tree.get(friction_group(setup, r))
            if g is not None and "alpha" in g.attrs:
                keys += [("friction", setup, f"runner{r}", q) for q in ("alpha", "beta")]
    for setup in ("hydraulic", "emulator"):
        for r in (1, 2):
            g = bundle.tree.get(inertia_group(setup, r))
            if g is not None and "J" in g.attrs:
                keys.append(("inertia", setup, f"runner{r}"))
    return keys


def check_truth(truth: Any, bundle, source: str | os.PathLike) -> None:
    """Check that a ``--truth`` document holds every value the report compares (issue #14).

    Parameters
    ----------
    truth : object
        The parsed JSON.
    bundle : rptcal.bundle.Bundle
        The bundle whose friction and inertia groups are compared.
    source : path
        The file, for the message.

    Raises
    ------
    InputError
        Not a JSON object, or a key missing or not a number, naming the key.
    """
    if not isinstance(truth, dict):
        raise InputError(f"{source}: not a truth.json of rptcal synth (a JSON object with "
                         f"'friction' and 'inertia'), got a {type(truth).__name__}")
    for keys in _truth_keys(bundle):
        node: Any = truth
        for depth, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                missing = ".".join(keys[: depth + 1])
                raise InputError(f"{source}: missing key '{missing}' (the report compares the "
                                 f"bundle's {'/'.join(keys[:3])} with it)")
            node = node[k]
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise InputError(f"{source}: '{'.'.join(keys)}' must be a number, got {node!r}")


def parameter_rows(bundle, truth: dict | None) -> tuple[list[list[Any]], list[str]]:
    """The rows and the header of the parameter table.

    Parameters
    ----------
    bundle : rptcal.bundle.Bundle
        The bundle.
    truth : dict or None
        The checked ``truth.json`` (:func:`check_truth`): adds the columns truth, error and
        within target (±2 % for the hydraulic setup and the inertias, ±5 % for the emulator
        drivetrain).

    Returns
    -------
    rows : list of list
        One row per quantity and runner: α [N·m·s], β [N·m], J [kg·m²].
    header : list of str
        The column headings.
    """
    rows: list[list[Any]] = []
    header = ["quantity", "runner", "identified", "std. error / spread"]
    if truth is not None:
        header += ["truth", "error", "within target"]

    def add(label: str, runner: int, value, std, tval, tol, unit: str) -> None:
        row: list[Any] = [f"{label} [{unit}]", f"runner{runner}", value, std]
        if truth is not None:
            if tval is None or value is None:
                row += [tval, None, H.Raw("–")]
            else:
                rel = float(value) / tval - 1.0
                row += [tval, H.Raw(f"{100 * rel:+.2f} %"),
                        H.verdict(abs(rel) <= tol, f"(±{100 * tol:g} %)")]
        rows.append(row)

    for r in (1, 2):
        g = bundle.tree.get(friction_group("hydraulic", r))
        if g is not None and "alpha" in g.attrs:
            add("α_a, hydraulic viscous friction", r, g.attrs["alpha"], g.attrs.get("alpha_std"),
                _truth_value(truth, "friction", "hydraulic", f"runner{r}", "alpha"), 0.02, "N·m·s")
            add("β_a, hydraulic static friction", r, g.attrs["beta"], g.attrs.get("beta_std"),
                _truth_value(truth, "friction", "hydraulic", f"runner{r}", "beta"), 0.02, "N·m")
    for r in (1, 2):
        g = bundle.tree.get(friction_group("emulator", r))
        if g is not None and "alpha" in g.attrs:
            add("α_b, emulator drivetrain (information)", r, g.attrs["alpha"], None,
                _truth_value(truth, "friction", "emulator", f"runner{r}", "alpha"), 0.05, "N·m·s")
            add("β_b, emulator drivetrain (information)", r, g.attrs["beta"], None,
                _truth_value(truth, "friction", "emulator", f"runner{r}", "beta"), 0.05, "N·m")
    for setup, sym in (("hydraulic", "J_a"), ("emulator", "J_b")):
        for r in (1, 2):
            g = bundle.tree.get(inertia_group(setup, r))
            if g is not None and "J" in g.attrs:
                add(f"{sym}, {setup} inertia (eq. 11, {g.attrs.get('n_tests', '?')} tests)", r,
                    g.attrs["J"], g.attrs.get("J_std"),
                    _truth_value(truth, "inertia", setup, f"runner{r}"), 0.02, "kg·m²")
                if "J_fit" in g.attrs:
                    add(f"{sym}, trajectory fit J_fit", r, g.attrs["J_fit"], None,
                        _truth_value(truth, "inertia", setup, f"runner{r}"), 0.02, "kg·m²")
    return rows, header
