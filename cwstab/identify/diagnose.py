"""What the residuals say about the model: one line each for structured residuals and a poor validation.

Structure (output error): the residual ``e`` of each estimation log is regressed on what the linear model lacks,
each passed through the fitted plant ``1/(J s² + B s + K)`` as if it were a torque (that is how such a term
would show in the roll):

- ``θ̂³`` — a cubic spring (stiffening or softening; a Duffing oscillator such as the Silverbox);
- ``θ̂|θ̂|`` — an asymmetric (quadratic) spring;
- ``sign(θ̂')`` — Coulomb friction;

with ``θ̂`` the fitted roll without its offset. The share of the residual's variance the best one explains (R²)
names the likely cause when it is at least :data:`R2_STRUCTURE`; otherwise coloured residuals are put down to
unmodelled linear dynamics (an extra pole, a lag) or coloured noise.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cwstab.identify.result import IdentResult, Trace
from cwstab.identify.sim import unit_responses
from cwstab.validate import FloatArray

R2_STRUCTURE = 0.1
"""Smallest share of the residual variance a candidate term must explain to be named as the cause."""
VALIDATION_DROP = 10.0
"""A validation fit this many points below the best estimation fit is reported."""

CAUSES = {
    "cubic": ("the cube of the roll", "a nonlinearity (a cubic, Duffing-like spring) the linear model lacks"),
    "square": ("θ|θ| of the roll", "a nonlinearity (an asymmetric spring) the linear model lacks"),
    "sign": ("the sign of the roll rate", "friction (Coulomb) the linear model lacks"),
}
ADVICE = {
    "cubic": "use the model within the test's amplitude and check it on a validation log",
    "square": "use the model within the test's amplitude and check it on a validation log",
    "sign": "crop the friction tail (--from/--to), fix the offset (--offset zero) or fit "
    "--method inverse-dynamics --coulomb",
    "linear": "crop the log (--from/--to), fix the offset (--offset zero) if the sensor reads 0 at rest, "
    "and check the model on a validation log",
}


def _rss(e: FloatArray, X: FloatArray) -> float:
    coef, *_ = np.linalg.lstsq(X, e, rcond=None)
    r = e - X @ coef
    return float(r @ r)


def _partial_r2(e: FloatArray, base: FloatArray, z: FloatArray) -> float:
    """Share of what ``base`` leaves of ``e`` that ``z`` explains (partial R²)."""
    r0 = _rss(e, base)
    return 0.0 if r0 <= 0 else max(0.0, 1.0 - _rss(e, np.column_stack((base, z))) / r0)


def structure(res: IdentResult, tr: Trace, offset: float) -> tuple[str, float]:
    """The most likely unmodelled term in the residual of one output-error trace and its R² (``"linear"``, 0
    when none explains :data:`R2_STRUCTURE`)."""
    m = res.model
    if tr.y.size < 20 or m.J <= 0:
        return "linear", 0.0
    Ts = float(np.median(np.diff(tr.t)))
    e = tr.y - tr.yhat
    th = tr.yhat - offset
    zero = np.zeros(th.size)
    terms = {"cubic": th**3, "square": th * np.abs(th), "sign": np.sign(np.gradient(th))}

    def through_plant(z: FloatArray) -> FloatArray:
        with np.errstate(all="ignore"):
            return unit_responses(m.K / m.J, m.B / m.J, 0.0, Ts, zero, z, free=False)[0]

    # the linear model's own directions (what a refit of J, K, B would absorb): θ̂ and the plant's response to
    # θ̂ and θ̂'; a term counts only for what it explains beyond them (partial R²)
    base = np.column_stack((np.ones_like(th), th, through_plant(th), through_plant(np.gradient(th))))
    best = ("linear", 0.0)
    for name, z in terms.items():
        g = through_plant(z)
        if not np.all(np.isfinite(g)) or float(np.ptp(g)) == 0.0:
            continue
        r2 = _partial_r2(e, base, g)
        if r2 > best[1]:
            best = (name, r2)
    return best if best[1] >= R2_STRUCTURE else ("linear", best[1])


def diagnose(res: IdentResult) -> IdentResult:
    """Add ``[identifiability] residuals`` (structured residuals) and ``validation`` (much worse than estimation)."""
    ident = dict(res.identifiability)
    est = [f for f in res.fits if f.role == "estimation"]
    coloured = [f for f in est if not f.whiteness.passed]
    cause = "linear"
    if coloured:
        worst = max(coloured, key=lambda f: f.whiteness.max_abs)
        share = 0.0
        if res.method == "output-error":
            tr = next(t for t in res.traces if t.name == worst.name and t.role == "estimation")
            offset = worst.initial_state[2] if worst.initial_state else 0.0
            cause, share = structure(res, tr, offset)
        unc = str(res.uncertainty.get("method", "iid"))
        wider = "the intervals are widened for it" if unc != "iid" else "the intervals assume white residuals"
        if cause == "linear":
            why = "unmodelled linear dynamics (an extra pole or lag) or coloured noise"
            follows = ""
        else:
            what, why = CAUSES[cause]
            follows = f"; {100 * share:.0f} % of the residual follows {what} through the plant"
        ident["residuals"] = (
            f"structured: NOT white in {worst.name} (autocorrelation up to {worst.whiteness.max_abs:.2f}){follows}: "
            f"likely {why}; {wider} ({unc}); {ADVICE[cause]}"
        )
    val = [f for f in res.fits if f.role == "validation"]
    if est and val:
        top = max(f.fit_pct for f in est)
        low = min(val, key=lambda f: f.fit_pct)
        if low.fit_pct < top - VALIDATION_DROP:
            why = CAUSES[cause][1] if cause != "linear" else "a different operating point, amplitude or setup"
            ident["validation"] = (
                f"much worse than estimation: {low.fit_pct:.1f} % on {low.name} against {top:.1f} %: likely {why}; "
                f"{ADVICE[cause]}, or re-test"
            )
    if ident == res.identifiability:
        return res
    return dataclasses.replace(res, identifiability=ident)
