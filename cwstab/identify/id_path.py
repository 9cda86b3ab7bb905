"""The inverse-dynamics path of :func:`cwstab.identify.identify` (the fit itself: :mod:`cwstab.identify.invdyn`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cwstab.identify.invdyn import IDFit, fit_inverse_dynamics, predict_torque
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, ParamEstimate, Trace
from cwstab.identify.uncertainty import corr_test, nrmse_fit
from cwstab.identify.verdicts import UNITS, Z95, _interval
from cwstab.logs import RollLog
from cwstab.model import RollModel


def roll_check(logs: Sequence[RollLog], model: RollModel, fit: IDFit, ident: dict[str, str], s: IdentSettings) -> None:
    """The output-error cross-check of an inverse-dynamics model of a stiff axis: simulated from the logged torque
    (initial state and offset fitted), it must reproduce the roll (fit % >= 0), else J, K, B are refused.

    Noise in the differentiated roll biases equation-error fits (errors in the variables: J and B shrink); a
    torque fit % alone does not show it. An integrating axis (K's interval reaching 0) drifts open loop, so it is
    not checked (its closed-loop log is what inverse dynamics is for).
    """
    from cwstab.identify.oe import _validate_oe, block_factor

    if "K" not in fit.names or fit.value("K") - Z95 * fit.stderr("K") <= 0.0:
        return
    worst = None
    for lg in logs:
        y, yhat, _ = _validate_oe(model, lg, s.delay or 0.0, False, block_factor(lg.Ts, s.block_hz))
        f = nrmse_fit(y, yhat)
        if worst is None or f < worst[0]:
            worst = (f, lg.name)
    if worst is None:
        return
    ident["roll_check"] = f"simulated from the torque, the model fits the roll of {worst[1]} by {worst[0]:.3g} %"
    if worst[0] < 0.0:
        why = (
            f"not identified: simulated from the logged torque, the inverse-dynamics model fits the roll of {worst[1]} "
            f"by {worst[0]:.3g} % (worse than its mean): noise in the differentiated roll biases inverse dynamics; "
            "use output error (the default) or a lower --id-cutoff"
        )
        for k in ("J", "K", "B"):
            if ident.get(k, "").startswith("identified"):
                ident[k] = why


def _identify_id(logs: Sequence[RollLog], s: IdentSettings, validation: Sequence[RollLog]) -> IdentResult:
    Td = s.delay or 0.0
    fit: IDFit = fit_inverse_dynamics(logs, coulomb=s.coulomb, stiffness=s.stiffness, cutoff_hz=s.id_cutoff_hz, Td=Td)
    ident = {"J": "identified", "B": "identified"}
    ident["K"] = "identified" if s.stiffness else "fixed at 0 (--no-stiffness: an integrating axis)"
    ident["Td"] = (
        f"fixed at {s.delay:g} s by --delay"
        if s.delay is not None
        else "not estimated: the inverse-dynamics method takes the delay from --delay"
    )
    K = max(fit.value("K"), 0.0)
    names_cov = [n for n in ("J", "K", "B") if n in fit.names]
    ix = [fit.names.index(n) for n in names_cov]
    cov_id = fit.cov[np.ix_(ix, ix)]
    params = [_interval(n, fit.value(n), fit.stderr(n), n in ("J", "B")) for n in ("J", "K", "B") if n in fit.names]
    if not s.stiffness:
        params.insert(1, ParamEstimate("K", 0.0, 0.0, 0.0, 0.0, UNITS["K"]))
    extra = tuple(_interval(n, fit.value(n), fit.stderr(n), False) for n in ("Fc", "offset") if n in fit.names)
    notes = [] if fit.value("K") >= 0 else [f"K estimate {fit.value('K'):.3g} < 0 clipped to 0 in [model]"]
    model = RollModel(fit.value("J"), K, max(fit.value("B"), 0.0), s.delay)
    fits, traces = [], []
    pairs = [(lg, "estimation", fit.t[i], fit.tau[i], fit.tau_hat[i]) for i, lg in enumerate(logs)]
    pairs += [(lg, "validation", *predict_torque(fit, lg, Td)) for lg in validation]
    for lg, role, t, tau, tau_hat in pairs:
        e = tau - tau_hat
        wt = corr_test(e, lags=s.lags)
        ind = corr_test(e, tau, lags=s.lags)
        fits.append(
            LogFit(
                lg.name,
                lg.path,
                lg.sha256,
                role,
                lg.n,
                lg.Ts,
                "torque",
                nrmse_fit(tau, tau_hat),
                float(np.sqrt(np.mean(e**2))),
                wt,
                ind,
            )
        )
        traces.append(Trace(lg.name, role, "torque", t, tau, tau_hat))
    roll_check(logs, model, fit, ident, s)
    coloured = [f.name for f in fits if f.role == "estimation" and not f.whiteness.passed]
    unc: dict[str, object] = (
        {
            "method": "coloured-ar",
            "reason": f"equation errors NOT white in {', '.join(coloured)}: the intervals use the AR-noise sandwich "
            "covariance (Ljung 1999 §9.3), each variance at least the i.i.d. one",
        }
        if coloured
        else {"method": "iid", "reason": "equation errors white"}
    )
    return IdentResult(
        model=model,
        method=s.method,
        params=tuple(params),
        fits=tuple(fits),
        identifiability=ident,
        notes=tuple(notes),
        extra=extra,
        traces=tuple(traces),
        residual_sigma=float(
            np.sqrt(np.mean(np.concatenate([a - b for a, b in zip(fit.tau, fit.tau_hat, strict=True)]) ** 2))
        ),
        settings=s,
        covariance=(tuple(names_cov), 0.5 * (cov_id + cov_id.T)),
        uncertainty=unc,
    )
