"""The fit-quality gate of ``fit-friction``: plateau count, speed coverage, standard errors.

Fewer than :data:`MIN_GOOD_PLATEAUS` plateaus, plateaus covering less than :data:`MIN_COVERAGE` of
the top speed, or (eq. 10 of the hydraulic setup) a relative standard error of α or β above the
first of :data:`REL_STD_LIMITS` make a marginal fit; above the second, a bad one
(:func:`fit_gate`).
"""

from __future__ import annotations

import numpy as np

from rptcal.friction.fit import FrictionFit, FrictionPlateaus

__all__ = ["REL_STD_LIMITS", "MIN_GOOD_PLATEAUS", "MIN_COVERAGE", "fit_gate"]

#: Relative standard error of alpha or beta above which the fit is marginal / bad [-].
REL_STD_LIMITS = (0.02, 0.1)
#: Fewest plateaus, and least relative speed coverage (max|ω| − min|ω|)/max|ω|, of a good fit.
MIN_GOOD_PLATEAUS = 6
MIN_COVERAGE = 0.5


def fit_gate(fit: FrictionFit, p: FrictionPlateaus, linear: bool) -> tuple[str, list[str]]:
    """Quality of a friction fit: plateau count and speed coverage; for the hydraulic eq. (10)
    also the relative standard errors of alpha and beta (module notes)."""
    level, reasons = 0, []
    aw = np.abs(p.omega)
    coverage = float((aw.max() - aw.min()) / aw.max()) if aw.size and aw.max() > 0 else 0.0
    if len(p) < MIN_GOOD_PLATEAUS:
        level = 1
        reasons.append(f"only {len(p)} plateaus (fewer than {MIN_GOOD_PLATEAUS})")
    if coverage < MIN_COVERAGE:
        level = 1
        reasons.append(f"the plateaus cover {aw.min():.4g}..{aw.max():.4g} rad/s only "
                       f"({100 * coverage:.0f} % of the top speed, less than "
                       f"{100 * MIN_COVERAGE:.0f} %)")
    if linear:
        for name, v, u in (("alpha", fit.alpha, fit.alpha_std), ("beta", fit.beta, fit.beta_std)):
            rel = abs(u / v) if v != 0 else float("inf")
            if not rel <= REL_STD_LIMITS[0]:
                k = 2 if not rel <= REL_STD_LIMITS[1] else 1
                level = max(level, k)
                reasons.append(f"{name} = {v:.4g} ± {u:.2g} ({100 * rel:.1f} % standard error, "
                               f"limit {100 * REL_STD_LIMITS[k - 1]:g} %)")
    return ("good", "marginal", "bad")[level], reasons
