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


MIN_DURATION_S = 2.0
"""Shortest estimation log accepted before any fit, s (the start grid works on 0.1 s blocks)."""


def check_min_length(logs: Sequence[RollLog]) -> None:
    """Raise "log too short" before any fitting when no log lasts :data:`MIN_DURATION_S`."""
    longest = max(logs, key=lambda lg: lg.duration)
    if longest.duration < MIN_DURATION_S:
        raise IdentificationError(
            f"{longest.path}: log too short: {longest.duration:.3g} s ({longest.n} rows); identification needs at "
            f"least {MIN_DURATION_S:g} s, and in practice two time constants of the slowest mode plus the delay"
        )


def moves(v: FloatArray, rest: bool) -> bool:
    """An input that carries information: it changes, or (log at rest, zero before it) it is on at the start."""
    return varies(v) or (rest and float(np.max(np.abs(v))) > 0.0)


def check_excitation(logs: Sequence[RollLog], rest: Sequence[bool] | None = None) -> None:
    """Raise when no log has any known input that changes (nothing to identify J, K, B from).

    A log fitted from rest (``rest[i]``) whose torque is on from its first sample is excited: the
    torque steps from zero at the start.
    """
    flags = list(rest) if rest is not None else [False] * len(logs)
    if any(moves(lg.tau_m, r) or moves(lg.tau_d, r) for lg, r in zip(logs, flags, strict=True)):
        return
    stuck = [lg.path for lg, r in zip(logs, flags, strict=True) if not r and starts_at_step(lg)]
    first = logs[0]
    raise IdentificationError(
        f"{first.path}: no excitation: columns 'motor_torque_Nm' and 'disturbance_torque_Nm' never change"
        + (f" (nor in the {len(logs) - 1} other logs)" if len(logs) > 1 else "")
        + "; put weights on and off or step the motors"
        + (f"; if the torque switched on at the first sample: {STEP_AT_START}" if stuck else "")
    )


def delay_identifiable(logs: Sequence[RollLog], rest: Sequence[bool] | None = None) -> tuple[bool, str]:
    """Whether Td can be estimated: only a motor command that changes carries delay information."""
    flags = list(rest) if rest is not None else [False] * len(logs)
    moving = [lg.name for lg, r in zip(logs, flags, strict=True) if moves(lg.tau_m, r)]
    if moving:
        return True, f"motor command changes in {', '.join(moving)}"
    return False, (
        "delay not identifiable: the motor command never changes in any log (the delay sits on the motor "
        "input; weights act without it); give --delay or add a motor step/PRBS log"
    )


NO_RESPONSE_FACTOR = 10.0
"""A slowest time constant beyond this many log lengths is no response at all, not a "record longer" answer."""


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
        lg = max(logs, key=lambda lg: lg.duration)
        if slow > NO_RESPONSE_FACTOR * longest:  # a degenerate fit: its time constant says nothing to record
            raise IdentificationError(
                f"{lg.path}: the roll does not respond to the torque within the log ({longest:.3g} s at "
                f"{1.0 / lg.Ts:.4g} Hz): the fit finds no mode that settles within {NO_RESPONSE_FACTOR:g}× the "
                f"log's length, so the log shows no torque → roll dynamics to identify{hint}"
            )
        raise IdentificationError(
            f"{lg.path}: log too short for the dynamics: {longest:.3g} s, the slowest mode has a "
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


INITIAL_MODES = ("auto", "rest", "free")
FLAT_WINDOW_S = 0.5
"""Longest start window examined by ``--initial auto``, s (at most a tenth of the log, at least 10 samples)."""
STEP_AT_START = (
    "a step at the start of the log cannot be separated from the initial state: record rest before the step "
    "or pass --initial rest"
)


def noise_sigma(y: FloatArray) -> float:
    """Robust white-noise σ of a signal from its first differences, floored at its quantisation (rad)."""
    dy = np.abs(np.diff(y))
    sigma = float(np.median(dy)) / (0.6745 * math.sqrt(2.0)) if dy.size else 0.0
    nz = dy[dy > 1e-12 * max(1.0, float(np.max(np.abs(y))))]
    quantum = float(np.min(nz)) if nz.size else 0.0
    return max(sigma, quantum / math.sqrt(12.0))


def initial_decision(log: RollLog, mode: str) -> tuple[bool, str]:
    """Whether ``log`` is fitted from rest (True) or with a free initial state, and the evidence.

    ``auto``: rest when the first samples are flat within the noise: a line fitted to the first
    ``min(0.5 s, 10 % of the log)`` changes by less than the noise σ (or by less than 3 of its standard
    errors); free otherwise.
    """
    if mode == "rest":
        return True, "rest (--initial rest): at rest with no torque before the first sample"
    if mode == "free":
        return False, "free (--initial free): initial angle, rate and offset fitted"
    n = max(10, min(round(FLAT_WINDOW_S / log.Ts), log.n // 10))
    n = min(n, log.n)
    y = log.theta[:n]
    tt = log.t[:n] - log.t[:n].mean()
    W = float(log.t[n - 1] - log.t[0])
    X = np.column_stack((np.ones(n), tt))
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    s_win = float(np.sqrt(r @ r / max(n - 2, 1)))
    sigma = max(noise_sigma(log.theta), s_win)
    se = s_win / math.sqrt(max(float(tt @ tt), 1e-300)) * W
    change = abs(float(coef[1]) * W)
    flat = change <= max(sigma, 3.0 * se)
    what = f"the first {W:.3g} s ({n} samples) change by {1e3 * change:.3g} mrad, noise σ {1e3 * sigma:.3g} mrad"
    if flat:
        return True, f"rest (auto: {what}: flat within the noise)"
    return False, f"free (auto: {what}: the log does not start at rest)"


def starts_at_step(log: RollLog) -> bool:
    """True when the motor or known torque is already on at the first sample (a step at the start)."""
    for v in (log.tau_m, log.tau_d):
        top = float(np.max(np.abs(v)))
        if top > 0 and abs(float(v[0])) > 0.01 * top:
            return True
    return False


ROLL_LIMIT_RAD = math.pi / 2
DEG = 180.0 / math.pi


def check_roll_range(log: RollLog) -> None:
    """Raise when the roll column is implausible in its stated unit (beyond ±π/2 rad)."""
    top = float(np.max(np.abs(log.theta)))
    if top <= ROLL_LIMIT_RAD:
        return
    col = log.roll_column or "roll"
    i = int(np.argmax(np.abs(log.theta)))
    stated = "deg" if log.roll_unit == "deg" else "rad"
    shown = top * DEG if stated == "deg" else top
    if stated == "rad" and top <= 90.0:
        likely = "if the values are degrees, name the column roll_deg or map it with --columns roll_deg=" + col
    else:
        likely = "it is not a roll angle in rad or deg (a torque or another signal mapped to roll?): check --columns"
    raise IdentificationError(
        f"{log.path}: column {col!r}, row {i + 1}: roll {shown:.4g} {stated} is beyond ±90° (±π/2 rad); {likely}"
    )


UNIT_FACTOR = DEG
UNIT_TOLERANCE = 3.0
"""A fit whose J, K and B all sit within this factor of 57.3× (or 1/57.3×) the reference wing's looks
like a degree/radian mix-up."""


def unit_suspicion(log_columns: Sequence[tuple[str, str]], J: float, K: float, B: float, ref: object) -> str | None:
    """A message when the fitted J, K, B are all about 57.3× off the reference model (a unit mix-up)."""
    from cwstab.model import RollModel

    if not isinstance(ref, RollModel) or K <= 0 or B <= 0:
        return None
    ratios = np.array([J / ref.J, K / ref.K, B / ref.B]) if ref.K > 0 and ref.B > 0 else np.array([J / ref.J])
    for factor, likely, said in ((1 / UNIT_FACTOR, "degrees", "rad"), (UNIT_FACTOR, "radians", "deg")):
        if np.all(np.abs(np.log(ratios / factor)) < math.log(UNIT_TOLERANCE)):
            cols = ", ".join(f"{c!r}" for c, u in log_columns if u == said) or "the roll column"
            return (
                f"column {cols}: the fit gives J = {J:.4g}, K = {K:.4g}, B = {B:.4g}, all about {factor:.3g}× "
                f"the reference wing (J {ref.J:g}); the roll looks like {likely}, not {said}: fix the column "
                f"name / --columns (or pass --no-unit-check if the rig really is this different)"
            )
    return None
