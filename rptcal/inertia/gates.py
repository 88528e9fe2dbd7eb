"""The fit-quality gate of a coast-down (good / marginal / bad)."""

from __future__ import annotations

import numpy as np

from rptcal.inertia.coastdown import Coastdown

__all__ = ["RMSE_RATIO_LIMITS", "J_DIFF_LIMITS", "START_DEV_LIMITS", "coastdown_quality"]

RMSE_RATIO_LIMITS = (1.3, 2.0)
#: Relative difference of J_fit and eq. (11) J above which they are marginal / bad [-].
J_DIFF_LIMITS = (0.005, 0.02)
#: Deviation of the deceleration just after T0 from the friction-only one: marginal / bad [-].
START_DEV_LIMITS = (0.04, 0.12)


def coastdown_quality(cd: Coastdown) -> tuple[str, list[str]]:
    """Fit-quality gate of one coast-down: ``"good"``, ``"marginal"`` or ``"bad"`` and why.

    Three checks, each against what a correct analysis gives:

    * the deceleration in the first second after ``T0`` against the friction-only one
      (:attr:`Coastdown.start_dev`): a hold is −100 %, a torque ramp tens of %; a correct
      release with a friction model within 1 % stays within a few % (limits
      :data:`START_DEV_LIMITS`);

    * the trajectory fit's residual RMS against the speed noise level (:attr:`Coastdown.noise`):
      a free deceleration with the right friction leaves only the encoder noise, a ratio of
      1.0–1.1; a release taken in a hold or a driven ramp, or a wrong friction model, leaves a
      misfit of rad/s (limits :data:`RMSE_RATIO_LIMITS`);
    * eq. (11) J against the fit's J_fit: they weigh the deceleration differently (eq. 11 by the
      end points, the fit by the whole curve) and agree to ≤ 0.1 % on a correct coast-down
      (limits :data:`J_DIFF_LIMITS`).

    Parameters
    ----------
    cd : Coastdown
        The analysis.

    Returns
    -------
    level : str
        The worst of the checks.
    reasons : list of str
        What is off, one sentence per failed check (empty when good).
    """
    level, reasons = 0, []
    ratio = cd.rmse_ratio
    dev = cd.start_dev if np.isfinite(cd.start_dev) else 0.0
    for value, limits, text in (
            (abs(dev), START_DEV_LIMITS,
             f"the deceleration in the first second after T0 = {cd.T0:.4g} s is "
             f"{100 * dev:+.1f} % off the friction-only one (release too early?)"),
            (ratio, RMSE_RATIO_LIMITS,
             f"trajectory fit RMS {cd.fit_rmse:.3g} rad/s is {ratio:.2f} × the speed noise "
             f"{cd.noise:.2g} rad/s"),
            (abs(cd.J_diff), J_DIFF_LIMITS,
             f"J_fit {cd.J_fit:.5g} and eq. (11) J {cd.J:.5g} kg·m² differ by "
             f"{100 * cd.J_diff:+.2f} %")):
        k = 2 if not value <= limits[1] else 1 if value > limits[0] else 0
        if k:
            reasons.append(f"{text} (limit {limits[k - 1]:g})")
        level = max(level, k)
    return ("good", "marginal", "bad")[level], reasons
