"""Identifiability checks: what the logs can and cannot tell, decided before and after the fit."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cwstab.errors import IdentificationError
from cwstab.identify.fit import BoolArray
from cwstab.logs import RollLog
from cwstab.validate import FloatArray

SAT_RUN_S = 0.5
"""Window of the moving average that decides which samples near a clip level are masked, s."""
SAT_MIN_COUNT = 10
"""Fewest samples exactly at the log's extreme value that count as IMU clipping."""
MAX_SAT_FRACTION = 0.2
"""More clipped samples than this fraction of a log is an error rather than masked out."""


def varies(v: FloatArray) -> bool:
    """True when a signal changes at all (beyond float rounding of its size)."""
    return bool(np.ptp(v) > 1e-9 * max(1.0, float(np.max(np.abs(v)))))


def saturation_mask(log: RollLog) -> tuple[BoolArray, str | None]:
    """Boolean mask of usable samples and a note when IMU clipping was found and masked out.

    Clipping shows as the log's extreme value repeated exactly on many samples (at least
    :data:`SAT_MIN_COUNT` and 0.2 s worth); a noisy signal reaches its extreme once (a noise-free
    signal is never declared clipped). Near the clip
    level the kept samples would be censored (only those the noise pushed below the limit), which
    biases the fit, so every sample whose 0.5 s moving average comes within 2.5 noise σ of the limit
    is masked too, with a margin of one window.
    """
    y = log.theta
    n = y.size
    w = max(5, math.ceil(SAT_RUN_S / log.Ts))
    at_ext = (y == np.max(y)) | (y == np.min(y))
    free = ~(at_ext[1:] | at_ext[:-1])
    if not free.any():
        return np.ones(n, dtype=bool), None
    sigma = float(np.median(np.abs(np.diff(y)[free]))) / (0.6745 * math.sqrt(2.0))
    if sigma == 0.0:  # noise-free or piecewise-constant: a flat top cannot be told from clipping
        return np.ones(n, dtype=bool), None
    smooth = np.convolve(y, np.ones(w) / w, mode="same")
    bad = np.zeros(n, dtype=bool)
    levels: list[str] = []
    for ext, sign in ((float(np.max(y)), 1.0), (float(np.min(y)), -1.0)):
        hits = y == ext
        if hits.sum() < max(SAT_MIN_COUNT, math.ceil(0.2 / log.Ts)):
            continue
        levels.append(f"{np.rad2deg(ext):.4g} deg")
        near = hits | (sign * (smooth - ext) > -2.5 * sigma)
        bad |= np.convolve(near.astype(float), np.ones(2 * w + 1), mode="same") > 0
    if not bad.any():
        return ~bad, None
    frac = float(bad.mean())
    first = int(np.flatnonzero(bad)[0])
    msg = (
        f"{log.path}: roll column saturated (IMU clipping at {' and '.join(levels)}); "
        f"{bad.sum()} samples from row {first + 1} are affected"
    )
    if frac > MAX_SAT_FRACTION:
        raise IdentificationError(f"{msg}: {100 * frac:.0f} % of the log, too much to identify from")
    return ~bad, msg + "; they are left out of the fit"


def check_excitation(logs: Sequence[RollLog]) -> None:
    """Raise when no log has any known input that changes (nothing to identify J, K, B from)."""
    if any(varies(lg.tau_m) or varies(lg.tau_d) for lg in logs):
        return
    first = logs[0]
    raise IdentificationError(
        f"{first.path}: no excitation: columns 'motor_torque_Nm' and 'disturbance_torque_Nm' never change"
        + (f" (nor in the {len(logs) - 1} other logs)" if len(logs) > 1 else "")
        + "; put weights on and off or step the motors"
    )


def delay_identifiable(logs: Sequence[RollLog]) -> tuple[bool, str]:
    """Whether Td can be estimated: only a motor command that changes carries delay information."""
    moving = [lg.name for lg in logs if varies(lg.tau_m)]
    if moving:
        return True, f"motor command changes in {', '.join(moving)}"
    return False, (
        "delay not identifiable: the motor command never changes in any log (the delay sits on the motor "
        "input; weights act without it); give --delay or add a motor step/PRBS log"
    )


def check_duration(
    logs: Sequence[RollLog], K: float, J: float, B: float, Td: float, *, integrating: bool = False
) -> None:
    """Raise when the longest log is shorter than two time constants of the slowest mode (plus Td).

    ``integrating`` (K indistinguishable from 0) takes the velocity time constant J/B instead of
    the near-zero pole's: a free axis has no position mode to wait for.
    """
    a, b = K / J, B / J
    disc = b * b - 4 * a
    if integrating or a <= 1e-6 * max(b * b, 1e-12):
        slow = 1.0 / max(b, 1e-12)  # integrating axis: the velocity time constant J/B
    elif disc < 0:
        slow = 2.0 / max(b, 1e-12)
    else:
        slow = 1.0 / max((b - math.sqrt(disc)) / 2.0, 1e-12)
    longest = max(lg.duration for lg in logs)
    need = 2.0 * slow + Td
    hint = "; if it is an integrating axis logged in closed loop, try --method inverse-dynamics" * (slow > longest)
    if longest < need:
        name = max(logs, key=lambda lg: lg.duration).path
        raise IdentificationError(
            f"{name}: log too short for the dynamics: {longest:.3g} s, the slowest mode has a "
            f"{slow:.3g} s time constant (delay {Td:.3g} s): record at least {need:.3g} s{hint}"
        )


def check_snr(names: Sequence[str], forced: Sequence[FloatArray], resid: Sequence[FloatArray]) -> float:
    """Raise when the inputs move the roll less than twice the residual noise in every log; return best SNR."""
    best = 0.0
    for f, r in zip(forced, resid, strict=True):
        noise = float(np.std(r))
        best = max(best, float(np.std(f)) / max(noise, 1e-300))
    if best < 2.0:
        raise IdentificationError(
            f"{names[0]}: too little excitation: the known torques move the roll by at most {best:.2g}× "
            "the noise (need >= 2); use larger weights or motor steps"
        )
    return best
