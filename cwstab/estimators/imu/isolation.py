"""Two IMUs, one fault: the cross-IMU consistency check that isolates the inconsistent IMU and re-admits it.

When both IMUs measure a quantity (a *pair*: both angles, both rates), the estimator compares them at every IMU
sample, for N rows at once (:class:`BatchIsolation`, run by :class:`cwstab.estimators.imu.batch.BatchImuObserver`):

* **Innovations.** For each channel c the innovation ``r_c = y_c − C_c x̂`` against the predictor's estimate
  (for a gyro ``C_c x̂ = θ̂' + b̂_c``, so its bias is taken out) is averaged by an exponential moving average
  ``m_c ← m_c + β (r_c − m_c)``, ``β = Ts_f / WINDOW_S``, over the samples its gate accepted. Both IMUs see the one
  rigid wing, so ``m_a − m_b`` of a pair is the average of the two sensors' *errors'* difference: white noise of
  variance ``(σ_a² + σ_b² + q_a²/12 + q_b²/12)·β/(2 − β)``, plus, for gyros, the two bias estimates' errors
  (their steady-state variances from the filter's P, not averaged away).
* **Suspect.** While one IMU's channel is rejected by its gate and the other IMU's channel of that kind is
  accepted, none of the first IMU's samples is used (a stuck IMU: the stale rule rejects its angle, not its
  quieter gyro, whose repeats it cannot tell from a sensor at rest).
  So is, for one sample, the IMU blamed (the larger ``|r_c|/σ_c``) for a pair's one-sample difference
  ``|r_a − r_b|`` beyond ``SUSPECT_SIGMA`` of its σ: a sensor stuck in motion is not used even before it is
  isolated (a healthy pair crosses 4 σ on 6e-5 of its samples, which then run on the other IMU alone).
* **Isolation.** An IMU is isolated when (a) a pair's ``|m_a − m_b|`` exceeds ``ISOLATE_SIGMA`` times that σ
  while both samples are accepted, or one sample's ``|r_a − r_b|`` exceeds ``INSTANT_SIGMA`` times its σ — the
  one isolated is the IMU whose own ``|m_c|/σ_c`` (``|r_c|/σ_c``) is larger, the one that disagrees with the
  model's prediction (a drifting or biased sensor pulls the fused estimate at most half way, so its
  innovation is the larger); or (b) one of its channels' gate has rejected ``ISOLATE_AFTER_S`` of
  samples in a row (NaN, stuck — the stale rule —, beyond the bound) while the other IMU's channel of that
  kind is accepted. At most one IMU is isolated at a time (an IMU is isolated only while the other is admitted).
* **Continue on the other.** An isolated IMU's channels take no measurement update: the estimator runs the
  steady-state gain of the remaining channel subset (:attr:`~cwstab.estimators.imu.design.ImuEstimatorDesign.gains`,
  designed beforehand), and its state is not reset — the switch moves no estimate, so the command does not jump
  (measured in tests/test_imu_two.py, docs/safety.md).
* **Recovery.** An isolated IMU is re-admitted after ``RECOVER_S`` in a row during which its every channel was
  accepted by its gate and every pair agreed within ``AGREE_SIGMA`` of the difference's σ.
* **Both lost** is the set's failure of today: every angle channel's gate failed, or failed while the other
  IMU is isolated (:meth:`cwstab.estimators.imu.batch.BatchGateSet.settle`), then the command ramps to zero.

The numbers are constants here (stated, not settings): a 0.5 s window, 6 σ (averaged) or 8 σ (one sample) to
isolate, 4 σ (one sample) to skip a sample, 3 σ to agree, 0.1 s of rejections, 2 s to recover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cwstab.validate import BoolArray, FloatArray, IntArray

WINDOW_S = 0.5
"""Time constant of the innovations' moving average, s."""
ISOLATE_SIGMA = 6.0
"""A pair's averaged difference beyond this many of its σ isolates an IMU."""
INSTANT_SIGMA = 8.0
"""One sample's difference beyond this many of its σ isolates an IMU at once."""
SUSPECT_SIGMA = 4.0
"""One sample's difference beyond this many of its σ: the sample blamed for it is not used (no isolation)."""
AGREE_SIGMA = 3.0
"""A pair agrees while its averaged difference is within this many of its σ."""
ISOLATE_AFTER_S = 0.1
"""Rejections in a row of one channel, this long while the other IMU's is accepted, isolate its IMU, s."""
RECOVER_S = 2.0
"""An isolated IMU agreeing this long in a row is re-admitted, s."""


@dataclass(frozen=True)
class IsolationParams:
    """The numbers of the consistency check of one design (module docstring).

    Attributes
    ----------
    imus : tuple of int
        The two IMUs' indices (``[sensors]``), in slot order.
    slot : tuple of int
        Per channel, the slot (0, 1) of its IMU in :attr:`imus`.
    pairs : tuple of (int, int)
        Channel indices measuring one quantity, slot 0's first.
    sigma : tuple of float
        Per channel, its white-noise σ (rad or rad/s).
    pair_sigma : tuple of float
        Per pair, the σ of the averaged difference ``m_a − m_b`` (rad or rad/s).
    pair_sigma_now : tuple of float
        Per pair, the σ of one sample's difference ``r_a − r_b`` (rad or rad/s).
    beta : float
        The moving average's coefficient per IMU sample.
    isolate_samples, recover_samples : int
        :data:`ISOLATE_AFTER_S` and :data:`RECOVER_S` in IMU samples.
    """

    imus: tuple[int, int]
    slot: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]
    sigma: tuple[float, ...]
    pair_sigma: tuple[float, ...]
    pair_sigma_now: tuple[float, ...]
    beta: float
    isolate_samples: int
    recover_samples: int


def isolation_params(
    channels: tuple[tuple[int, str, float, float], ...], bias_var: dict[int, float], Ts_fast: float
) -> IsolationParams | None:
    """The check of ``channels`` (``(imu, kind, σ, quantum)`` each), None unless two IMUs share a channel kind.

    Parameters
    ----------
    channels : tuple
        Per channel: IMU index, ``"angle"``/``"rate"``, white-noise σ and quantisation step (rad or rad/s).
    bias_var : dict
        Per channel index of a gyro, the steady-state variance of its bias estimate, (rad/s)².
    Ts_fast : float
        IMU sample time, s.
    """
    imus = sorted({c[0] for c in channels})
    if len(imus) != 2:
        return None
    pairs = []
    for kind in ("angle", "rate"):
        idx = [i for i, c in enumerate(channels) if c[1] == kind]
        if len(idx) == 2:
            pairs.append((idx[0], idx[1]) if channels[idx[0]][0] == imus[0] else (idx[1], idx[0]))
    if not pairs:
        return None
    beta = min(1.0, Ts_fast / WINDOW_S)
    shrink = beta / (2.0 - beta)
    pair_sigma, pair_sigma_now = [], []
    for a, b in pairs:
        white = sum(channels[c][2] ** 2 + channels[c][3] ** 2 / 12.0 for c in (a, b))
        # a gyro's bias estimate: its filter variance, and the error of its first-sample start (one σ², which
        # the filter only works off over the bias time constant)
        bias = sum(bias_var[c] + channels[c][2] ** 2 for c in (a, b) if c in bias_var)
        pair_sigma.append(math.sqrt(white * shrink + bias))
        pair_sigma_now.append(math.sqrt(white + bias))
    return IsolationParams(
        imus=(imus[0], imus[1]),
        slot=tuple(imus.index(c[0]) for c in channels),
        pairs=tuple(pairs),
        sigma=tuple(c[2] for c in channels),
        pair_sigma=tuple(pair_sigma),
        pair_sigma_now=tuple(pair_sigma_now),
        beta=beta,
        isolate_samples=max(1, math.ceil(ISOLATE_AFTER_S / Ts_fast - 1e-9)),
        recover_samples=max(1, math.ceil(RECOVER_S / Ts_fast - 1e-9)),
    )


class BatchIsolation:
    """The consistency check of ``n`` rows: which IMU each row has isolated, and the counts.

    Attributes
    ----------
    isolated : (2, n) bool array
        Slot s of row i isolated now.
    isolations, recoveries : (n,) int array
        Isolations and re-admissions since reset.
    """

    def __init__(self, params: IsolationParams, n: int) -> None:
        self.params = params
        self.n = n
        p = params
        self._a = np.array([a for a, _ in p.pairs], dtype=np.int64)
        self._b = np.array([b for _, b in p.pairs], dtype=np.int64)
        sig = np.asarray(p.sigma, dtype=float)
        self._inv_a, self._inv_b = (1.0 / sig[self._a])[:, None], (1.0 / sig[self._b])[:, None]
        self._s = np.asarray(p.pair_sigma, dtype=float)[:, None]
        self._s_now = np.asarray(p.pair_sigma_now, dtype=float)[:, None]
        self._slot = np.asarray(p.slot, dtype=np.int64)
        self._of = [np.flatnonzero(self._slot == k) for k in (0, 1)]
        self.reset()

    def reset(self) -> None:
        """Nothing isolated, averages zero, counters zero."""
        p, n = self.params, self.n
        self.isolated = np.zeros((2, n), dtype=bool)
        self.isolations = np.zeros(n, dtype=np.int64)
        self.recoveries = np.zeros(n, dtype=np.int64)
        self._m = np.zeros((len(p.slot), n))
        self._agree = np.zeros((2, n), dtype=np.int64)
        self._doubt = np.zeros((2, n), dtype=bool)

    @property
    def mask(self) -> IntArray:
        """Per row, bit ``imus[s]`` set while slot s is isolated."""
        p = self.params
        return np.asarray((self.isolated[0] << p.imus[0]) | (self.isolated[1] << p.imus[1]), dtype=np.int64)

    def admitted(self, c: int) -> BoolArray:
        """Rows whose IMU of channel ``c`` is not isolated."""
        return np.asarray(~self.isolated[self.params.slot[c]], dtype=bool)

    def usable(self, ok: BoolArray) -> BoolArray:
        """Which samples ``(m, n)`` the update may use: accepted by their gate, their IMU not isolated, and not
        *suspect* — an IMU one of whose channels its gate rejects while the other IMU's channel of that kind is
        accepted (a stuck IMU's stuck gyro is not told by its own gate), or whose sample is the one blamed for a
        pair's one-sample difference beyond ``SUSPECT_SIGMA``, gives no sample this time."""
        ok_a, ok_b = ok[self._a], ok[self._b]
        out = self.isolated | self._doubt
        out[0] |= np.any(~ok_a & ok_b, axis=0)
        out[1] |= np.any(~ok_b & ok_a, axis=0)
        return np.asarray(ok & ~out[self._slot], dtype=bool)

    def step(self, innov: FloatArray, ok: BoolArray, runs: list[IntArray]) -> None:
        """One IMU sample: innovations ``(m, n)``, the gates' decisions ``(m, n)`` and rejection runs per channel."""
        p = self.params
        m = self._m
        m += np.where(ok, p.beta * (np.where(ok, innov, 0.0) - m), 0.0)
        iso = self.isolated
        a, b = self._a, self._b
        ok_a, ok_b = ok[a], ok[b]
        both = ok_a & ok_b
        d = np.abs(m[a] - m[b])
        free = ~iso[0] & ~iso[1]
        # the averaged difference (a drift, a bias step): blame the larger averaged innovation
        fire = both & (d > ISOLATE_SIGMA * self._s) & free
        worse_b = np.abs(m[b]) * self._inv_b > np.abs(m[a]) * self._inv_a
        # one sample's difference far beyond its noise (a sensor stuck in motion, a jump): the larger innovation
        r_a, r_b = np.where(both, innov[a], 0.0), np.where(both, innov[b], 0.0)
        now = both & (np.abs(r_a - r_b) > INSTANT_SIGMA * self._s_now) & free & ~fire
        now_b = np.abs(r_b) * self._inv_b > np.abs(r_a) * self._inv_a
        doubt = both & (np.abs(r_a - r_b) > SUSPECT_SIGMA * self._s_now)
        self._doubt[0] = np.any(doubt & ~now_b, axis=0)
        self._doubt[1] = np.any(doubt & now_b, axis=0)
        # a channel rejected this long while its partner is accepted: its IMU is the lost one
        run = np.stack(runs)
        new = np.empty((2, self.n), dtype=bool)
        new[0] = np.any((fire & ~worse_b) | (now & ~now_b) | ((run[a] >= p.isolate_samples) & ok_b), axis=0)
        new[1] = np.any((fire & worse_b) | (now & now_b) | ((run[b] >= p.isolate_samples) & ok_a), axis=0)
        new &= free
        agree = np.all(both & (d <= AGREE_SIGMA * self._s), axis=0)
        if new.any():
            new[1] &= ~new[0]  # both blamed on one sample (two pairs disagreeing on which): isolate slot 0's only
            self.isolations += new[0] | new[1]
            iso |= new
        if not iso.any():
            return
        ok_slot = np.stack([np.all(ok[self._of[0]], axis=0), np.all(ok[self._of[1]], axis=0)])
        self._agree = np.where(iso & agree & ok_slot & ~new, self._agree + 1, 0)
        back = iso & (self._agree >= p.recover_samples)
        if back.any():
            self.recoveries += back[0] | back[1]
            iso &= ~back
            self._agree = np.where(back, 0, self._agree)
