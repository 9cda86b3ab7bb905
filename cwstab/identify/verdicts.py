"""Intervals and verdicts of the identification: 95 % intervals, bootstrap errors, the lag's likelihood-ratio test."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from cwstab.identify.fit import FitData, OEFit
from cwstab.identify.result import IdentResult, ParamEstimate
from cwstab.validate import FloatArray

Z95 = 1.959963984540054
TD_MAX_STDERR = 0.1
"""A fitted delay with a larger standard error (s) is reported as not identifiable."""
UNITS = {"J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad", "Td": "s", "Tm": "s", "Fc": "N·m", "offset": "N·m"}
LR_LAG = 10.83
"""99.9 % quantile of χ²₁: the likelihood-ratio threshold for keeping a motor lag."""
CI_MAX_RATIO = 3.0
"""A parameter whose 95 % interval spans more than this factor (high/low) is not identified."""


def _interval(name: str, value: float, se: float, log_scale: bool) -> ParamEstimate:
    if log_scale and value > 0:
        rel = min(se / value, 300.0)
        lo, hi = value * math.exp(-Z95 * rel), value * math.exp(Z95 * rel)
    else:
        lo, hi = value - Z95 * se, value + Z95 * se
        if name in ("K", "Td", "Tm"):
            lo = max(lo, 0.0)
    return ParamEstimate(name, float(value), float(se), float(lo), float(hi), UNITS.get(name, ""))


def _with_bootstrap(p: ParamEstimate, draws: FloatArray) -> ParamEstimate:
    """Bootstrap standard error and a normal-approximation 95 % interval ``value ± 1.96 se*``.

    (Percentiles of a few dozen replicates under-cover: 82–90 % measured with 50; see docs.)
    """
    se = float(np.std(draws, ddof=1)) if draws.size > 1 else 0.0
    lo, hi = p.value - Z95 * se, p.value + Z95 * se
    if p.name in ("K", "Td", "Tm"):
        lo = max(lo, 0.0)
    return dataclasses.replace(p, boot_stderr=se, boot_low=lo, boot_high=hi)


def _physical_cov(fit: OEFit, cov: FloatArray) -> tuple[list[str], FloatArray]:
    """Covariance of (J, K, B[, Td][, Tm]) in SI units from that of the optimiser's vector."""
    names = ["J", "K", "B", *(["Td"] if fit.td_free else []), *(["Tm"] if fit.tm_free else [])]
    D = np.array([fit.J, fit.k_scale, fit.B, *([1.0] * (len(names) - 3))])
    p = len(names)
    T = np.diag(D)
    if fit.td_free and fit.tm_free:  # the optimiser's S = Td + Tm: Td = S − Tm
        T[3, 4] = -1.0
    c = T @ cov[:p, :p] @ T.T
    return names, 0.5 * (c + c.T)


def _rss(fit: OEFit, data: Sequence[FitData]) -> tuple[float, int]:
    r = np.concatenate([w * e[d.mask] for w, e, d in zip(fit.weights, fit.resid, data, strict=True)])
    return float(r @ r), int(r.size)


def _lr_stat(lag: OEFit, nolag: OEFit, data: Sequence[FitData]) -> float:
    """Likelihood-ratio statistic ``N log(RSS₀/RSS₁)`` of the lag (≈ χ²₁ under no lag, Gaussian noise)."""
    r1, n = _rss(lag, data)
    r0, _ = _rss(nolag, data)
    return float(n * math.log(max(r0, 1e-300) / max(r1, 1e-300)))


def _lag_verdict(fit: OEFit, names: list[str], cov: FloatArray, max_lag: float, lr: float) -> tuple[bool, str]:
    """Whether the fitted motor lag is identified, and why (its own check: told apart from the delay?).

    Kept only when (1) not on the search bound, (2) the fit with the lag is better than the fit with
    the delay alone by a likelihood-ratio statistic above the 99.9 % χ²₁ quantile (the Jacobian interval
    alone is too optimistic near Tm = 0, where the lag is first indistinguishable from extra delay),
    and (3) its 95 % interval excludes 0 and spans at most :data:`CI_MAX_RATIO`."""
    i = names.index("Tm")
    se = math.sqrt(max(cov[i, i], 0.0))
    lo, hi = fit.Tm - Z95 * se, fit.Tm + Z95 * se
    corr = ""
    if "Td" in names:
        j = names.index("Td")
        den = math.sqrt(max(cov[i, i] * cov[j, j], 1e-300))
        corr = f", correlation with Td {cov[i, j] / den:+.3f}"
    what = f"Tm = {fit.Tm:.4g} ± {se:.2g} s (95 % [{max(lo, 0.0):.3g}, {hi:.3g}] s{corr}; LR {lr:.3g})"
    if "Tm" in fit.at_bound:
        return False, (
            f"not identified: {what} reached the search bound --max-lag {max_lag:g} s; widen --max-lag "
            "if the motor really is that slow"
        )
    if lr < LR_LAG:
        return False, (
            f"not identified: {what}: the lag does not fit better than extra delay (likelihood ratio < {LR_LAG:g}); "
            "it is fitted as part of Td"
        )
    if lo <= 0.0:
        return False, (
            f"not identified: {what} cannot be told apart from the delay (the interval reaches 0); the lag is "
            "fitted as part of Td"
        )
    if hi / lo > CI_MAX_RATIO:
        return False, (
            f"not identified: {what}: the 95 % interval spans more than a factor {CI_MAX_RATIO:g}; the lag is "
            "fitted as part of Td"
        )
    return True, f"identified ({what})"


def _width_verdict(p: ParamEstimate) -> str | None:
    """A reason when the 95 % interval of ``p`` is wider than :data:`CI_MAX_RATIO` (high/low)."""
    if p.low > 0 and p.high / p.low <= CI_MAX_RATIO:
        return None
    if p.low <= 0:
        return f"not identified: its 95 % interval [{p.low:.3g}, {p.high:.3g}] {p.unit} reaches 0"
    return (
        f"not identified: its 95 % interval [{p.low:.4g}, {p.high:.4g}] {p.unit} spans a factor "
        f"{p.high / p.low:.3g} > {CI_MAX_RATIO:g}"
    )


MIN_FIT_PCT = 10.0
"""Best estimation fit % below which the model is refused (it explains almost nothing of the logs)."""


def refusals(res: IdentResult) -> IdentResult:
    """The refusals every method path shares, applied to a finished result (J, K, B marked "not identified").

    - a negative fit % on any estimation log (the model is worse than the log's mean), or a best estimation
      fit % below :data:`MIN_FIT_PCT`;
    - a 95 % interval of J, K or B wider than a factor :data:`CI_MAX_RATIO` (or reaching 0 for J and B): the
      output-error path decides this itself (with the integrating-axis wording for K), so it is applied here
      to the other paths.
    """
    ident = dict(res.identifiability)
    est = [f for f in res.fits if f.role == "estimation" and math.isfinite(f.fit_pct)]
    reason = None
    if est:
        worst = min(est, key=lambda f: f.fit_pct)
        best = max(f.fit_pct for f in est)
        what = "torque" if worst.quantity == "torque" else "roll"
        if worst.fit_pct < 0.0:
            reason = (
                f"not identified: the model's {what} fits {worst.name} by {worst.fit_pct:.4g} % (worse than the "
                "log's mean): wrong method, delay or units; check the log and the method"
            )
        elif best < MIN_FIT_PCT:
            reason = (
                f"not identified: the model explains only {best:.3g} % of the {what} at best (fit % below "
                f"{MIN_FIT_PCT:g}): too little signal against the noise, or a wrong model"
            )
    for p in res.params:
        if p.name not in ("J", "K", "B") or not ident.get(p.name, "").startswith("identified"):
            continue
        if reason is not None:
            ident[p.name] = reason
        elif res.method != "output-error":
            wide = _width_verdict(p)
            if wide is not None:
                ident[p.name] = wide
    if ident == res.identifiability:
        return res
    return dataclasses.replace(res, identifiability=ident)
