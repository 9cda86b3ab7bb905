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


MIN_FIT_SAMPLES = 120
"""Fewest samples of the longest estimation log accepted before any fit (scale-free: the ARX start needs two
levels of at least 60 blocks)."""


def check_min_length(logs: Sequence[RollLog]) -> None:
    """Raise "log too short" before any fitting when no log has :data:`MIN_FIT_SAMPLES` samples."""
    longest = max(logs, key=lambda lg: lg.n)
    if longest.n < MIN_FIT_SAMPLES:
        raise IdentificationError(
            f"{longest.path}: log too short: {longest.duration:.3g} s ({longest.n} rows); identification needs at "
            f"least {MIN_FIT_SAMPLES} samples, and in practice two time constants of the slowest mode plus the delay"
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
    logs: Sequence[RollLog],
    K: float,
    J: float,
    B: float,
    Td: float,
    *,
    integrating: bool = False,
    allow_short: bool = False,
) -> str | None:
    """Raise when the longest log is shorter than two time constants of the slowest mode (plus Td).

    ``integrating`` (K indistinguishable from 0) takes the velocity time constant J/B instead of
    the near-zero pole's: a free axis has no position mode to wait for. With ``allow_short``
    (``--allow-short``) the refusal is returned as a note instead (None when the log is long enough).
    A slowest time constant beyond :data:`NO_RESPONSE_FACTOR` log lengths is refused as no response (never
    "record 1e11 s"); a velocity time constant J/B shorter than a sample is returned as a note (J unresolved).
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
            raise IdentificationError(  # not a short log either: --allow-short does not accept it
                f"{lg.path}: the roll does not respond to the torque within the log ({longest:.3g} s at "
                f"{1.0 / lg.Ts:.4g} Hz): the fit finds no mode that settles within {NO_RESPONSE_FACTOR:g}× the "
                f"log's length, so the log shows no torque → roll dynamics to identify{hint}"
            )
        msg = (
            f"{lg.path}: log too short for the dynamics: {longest:.3g} s, the slowest mode has a "
            f"{slow:.3g} s time constant (delay {Td:.3g} s): record at least {need:.3g} s{hint}"
        )
        if allow_short:
            return msg + " (accepted with --allow-short: the intervals show what the log can tell)"
        raise IdentificationError(msg + " (or pass --allow-short)")
    Ts = min(lg.Ts for lg in logs)
    if (integrating or a <= 1e-6 * max(b * b, 1e-12)) and slow < Ts:  # J/B below a sample: J is not seen
        lg = min(logs, key=lambda lg: lg.Ts)
        return (
            f"{lg.path}: J is not resolved by the data: the velocity time constant J/B = {slow:.3g} s is shorter "
            f"than a sample ({Ts:.3g} s), so the log shows only roll rate ∝ torque (θ' ≈ τ/B, as under a rate "
            "controller); J and its interval say nothing about the inertia — log faster or excite open loop"
        )
    return None


def check_snr(
    names: Sequence[str],
    forced: Sequence[FloatArray],
    resid: Sequence[FloatArray],
    *,
    data_ratio: float | None = None,
) -> float:
    """Raise when the inputs move the roll less than twice the residual noise in every log; return best SNR.

    ``data_ratio`` is the same ratio of the least-squares start (:func:`cwstab.identify.start.start_ratio`): when
    the data show the torques move the roll (``>= 2``) but the final fit does not, the fit did not converge, and
    the message says so instead of blaming the excitation.
    """
    best = 0.0
    for f, r in zip(forced, resid, strict=True):
        noise = float(np.std(r))
        best = max(best, float(np.std(f)) / max(noise, 1e-300))
    if best < 2.0:
        if data_ratio is not None and data_ratio >= 2.0:
            raise IdentificationError(
                f"{names[0]}: the fit did not converge: the least-squares start from the data moves the roll by "
                f"{data_ratio:.3g}× what it leaves, the final fit only by {best:.2g}×; try --initial free, "
                "--delay, or crop the log with --from/--to"
            )
        shown = max(best, data_ratio or 0.0)
        raise IdentificationError(
            f"{names[0]}: too little excitation: the known torques move the roll by at most {shown:.2g}× "
            "the rest of the signal (the least-squares response from the data; need >= 2); use larger weights "
            "or motor steps"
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


QUIET_RATIO = 0.5
"""A start window counts as at rest only if its spread is at most this fraction of the whole log's."""
SWITCH_ON_SAMPLES = 10
"""Window of the switch-on test of ``--initial auto`` (torque on at the first sample), samples."""
SWITCH_ON_QUIET = 0.2
"""Spread of that window against the whole log's, at most (a switch-on step has not moved the roll yet)."""


def _flat(log: RollLog, n: int) -> tuple[bool, float, float, float, int]:
    """Line fit to the first ``n`` samples: (flat, change, noise σ, window, n); flat = change within the noise."""
    n = min(max(n, 3), log.n)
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
    return change <= max(sigma, 3.0 * se), change, sigma, W, n


def _quiet(log: RollLog, n: int, ratio: float) -> bool:
    """The first ``n`` samples spread by at most ``ratio`` × the whole log's spread (the start is quieter)."""
    return float(np.std(log.theta[:n])) <= ratio * float(np.std(log.theta))


def start_window(log: RollLog, window_s: float | None = None) -> int:
    """Samples of the start window: ``window_s`` (the plant's ``1/ωn`` in the fit; :data:`FLAT_WINDOW_S` before
    any fit), at most a tenth of the log, at least 10 samples."""
    w = FLAT_WINDOW_S if window_s is None else window_s
    return max(10, min(round(w / log.Ts), log.n // 10))


def initial_decision(log: RollLog, mode: str, window_s: float | None = None) -> tuple[bool, str]:
    """Whether ``log`` is fitted from rest (True) or with a free initial state, and the evidence.

    ``auto``: rest when the first samples are flat within the noise: a line fitted to the first
    ``min(window_s, 10 % of the log)`` (at least 10 samples; ``window_s`` is the plant's ``1/ωn`` from the fit,
    0.5 s before it) changes by less than the noise σ (or by less than 3
    of its standard errors) and that window spreads by at most :data:`QUIET_RATIO` of the whole log (an
    oscillation already running is not rest). A **switch-on step** — the torque already on at the first sample —
    is rest when the first :data:`SWITCH_ON_SAMPLES` samples are flat and spread by at most
    :data:`SWITCH_ON_QUIET` of the log (the roll has not moved yet). Free otherwise.
    """
    if mode == "rest":
        return True, "rest (--initial rest): at rest with no torque before the first sample"
    if mode == "free":
        return False, "free (--initial free): initial angle, rate and offset fitted"
    n0 = start_window(log, window_s)
    flat, change, sigma, W, n = _flat(log, n0)
    what = f"the first {W:.3g} s ({n} samples) change by {1e3 * change:.3g} mrad, noise σ {1e3 * sigma:.3g} mrad"
    if flat and _quiet(log, n, QUIET_RATIO):
        return True, f"rest (auto: {what}: flat within the noise)"
    if starts_at_step(log):
        flat_s, change_s, sigma_s, W_s, n_s = _flat(log, SWITCH_ON_SAMPLES)
        if flat_s and _quiet(log, n_s, SWITCH_ON_QUIET):
            return True, (
                f"rest (auto: a switch-on step: the torque is on at the first sample and the first {W_s:.3g} s "
                f"({n_s} samples) change by {1e3 * change_s:.3g} mrad, noise σ {1e3 * sigma_s:.3g} mrad: at rest, "
                "fitted from rest with no torque before the log)"
            )
    if flat:
        return False, f"free (auto: {what}, but the window spreads like the rest of the log: not at rest)"
    return False, f"free (auto: {what}: the log does not start at rest)"


OFFSET_MODES = ("auto", "free", "zero")


def offset_decision(
    log: RollLog, mode: str, initial: str, rest: bool, window_s: float | None = None
) -> tuple[bool, str]:
    """Whether a constant sensor offset is fitted for ``log`` (True) and why (``--offset``).

    ``free``: fitted. ``zero``: the sensor reads 0 at the rig's rest (an encoder zeroed at rest); that claim is
    about the rest position at the first sample, so it needs the log to start at rest (an error otherwise).
    ``auto`` (default): ``zero`` with an explicit ``--initial rest`` when the first samples read 0 within the noise
    (``|mean| <= 3 σ/√n`` over the start window, or over the first :data:`SWITCH_ON_SAMPLES` of a log whose torque
    is on at its first sample), else ``free`` (an IMU's bias: the wing's logs).
    """
    if mode == "free":
        return True, "free (--offset free): a constant sensor offset fitted"
    if mode == "zero":
        if not rest:
            raise IdentificationError(
                f"{log.path}: --offset zero: the log does not start at rest (--initial {initial} decided free); "
                "the zero of the sensor is the rest position at the first sample: use --initial rest or --offset free"
            )
        return False, "zero (--offset zero): the sensor reads 0 at rest"
    if initial == "rest":
        # a log that starts at a step moves after its first samples: only those read the rest position
        n = min(SWITCH_ON_SAMPLES, log.n) if starts_at_step(log) else start_window(log, window_s)
        m = float(np.mean(log.theta[:n]))
        bound = 3.0 * noise_sigma(log.theta) / math.sqrt(n)
        if abs(m) <= bound:
            return False, (
                f"zero (auto: --initial rest and the first {n} samples read {1e3 * m:.3g} mrad, within "
                f"{1e3 * bound:.3g} mrad of 0: a sensor zeroed at rest)"
            )
        return True, f"free (auto: the first {n} samples read {1e3 * m:.3g} mrad, not 0: an offset is fitted)"
    return True, f"free (auto with --initial {initial}: a constant sensor offset fitted)"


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
