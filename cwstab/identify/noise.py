"""Sensor noise from a record: the white σ of an angle or rate channel, and a gyro's bias and bias instability.

- **White σ** (:func:`white_sigma`): the difference-based estimator of Gasser, Sroka & Jennen-Steinmetz
  (1986, *Biometrika* 73, 625–633) for equispaced samples, ``σ̂² = Σ (x[i−1] − 2x[i] + x[i+1])² / (6 (n − 2))``.
  The second difference cancels any level and slope, so a smooth signal (the plant's motion, or the slow model
  error an output-error residual carries) leaves it; only the white part is left. Its 95 % interval is a χ²
  interval with Satterthwaite's effective degrees of freedom ``ν = 2 σ̂⁴ / Var(σ̂²)``, the variance estimated
  from the data as that of a mean of a 2-dependent sequence (lags 0..2 of the squared differences), so a
  non-Gaussian noise (quantisation) widens it as it should. For Gaussian white noise ν ≈ 0.514 n.
- **Rest σ** (:func:`rest_sigma`): the sample standard deviation of a still segment about a fitted line,
  with the χ²(n − 2) interval.
- **Allan deviation** (:func:`allan_deviation`): the overlapping estimator of IEEE Std 952-1997 (Annex C) on
  the integrated rate; interval: χ² with ``N/m − 1`` degrees of freedom (the standard, conservative count of
  independent clusters). For white rate noise of σ at sample time Ts the Allan variance is ``σ² Ts / τ``;
  for a rate random walk of intensity K, ``K² τ / 3`` (checked in tests/test_identify_noise.py).
- **Gyro** (:func:`gyro_noise`): rest segments found from the record itself (:func:`rest_mask`); on the
  longest one the white σ (as above), the bias (the mean, with a block-means interval), the σ of means over
  ``avg_s`` (0.1 s: the control period) and the bias instability ``min σ_A(τ) / 0.664`` (IEEE Std 952's flat
  floor ``σ_A = B·√(2 ln 2 / π)``) with the τ where it is reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from cwstab.validate import FloatArray

LEVEL = 0.95
"""Confidence level of every interval."""
BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
"""σ_A at the flicker floor per unit of bias instability (IEEE Std 952-1997: 0.664)."""
MIN_SAMPLES = 20
"""Fewest samples an estimate is made from."""


@dataclass(frozen=True)
class SigmaEstimate:
    """A standard deviation with its 95 % interval (in the unit of the samples).

    ``dof`` is the (effective) number of degrees of freedom of the χ² interval, ``n`` the samples used.
    """

    value: float
    low: float
    high: float
    dof: float
    n: int
    method: str
    first_difference: float | None = None
    """The same σ from first differences (von Neumann's ``Σ Δx² / 2(n − 1)``): equal within the noise when the
    noise is white at the sample rate; larger when the record is correlated over a few samples."""

    @property
    def white(self) -> bool:
        """Whether the first- and second-difference estimates agree (within 5 % + 3/√n): white at the sample rate."""
        if self.first_difference is None or not self.value > 0:
            return True
        return abs(self.first_difference / self.value - 1.0) <= 0.05 + 3.0 / math.sqrt(self.n)

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the interval."""
        return self.low <= x <= self.high


def _chi2_interval(var: float, dof: float) -> tuple[float, float]:
    a = (1.0 - LEVEL) / 2.0
    lo = math.sqrt(var * dof / float(stats.chi2.ppf(1.0 - a, dof)))
    hi = math.sqrt(var * dof / float(stats.chi2.ppf(a, dof)))
    return lo, hi


def white_sigma(x: FloatArray) -> SigmaEstimate | None:
    """The white σ of uniformly sampled ``x`` from its second differences (module doc); None below 20 samples."""
    x = np.asarray(x, dtype=float)
    if x.size < MIN_SAMPLES:
        return None
    z2 = np.square(x[:-2] - 2.0 * x[1:-1] + x[2:]) / 6.0
    n = z2.size
    var = float(z2.mean())
    if not var > 0.0:
        return SigmaEstimate(0.0, 0.0, 0.0, float(n), x.size, "second differences (all equal)")
    c = z2 - var
    gamma = [float(c @ c) / n] + [float(c[k:] @ c[:-k]) / n for k in (1, 2)]
    var_mean = max(gamma[0] + 2.0 * (gamma[1] + gamma[2]), 1e-3 * gamma[0]) / n
    dof = max(2.0 * var * var / var_mean, 1.0)
    lo, hi = _chi2_interval(var, dof)
    first = math.sqrt(float(np.mean(np.square(np.diff(x)))) / 2.0)
    return SigmaEstimate(math.sqrt(var), lo, hi, dof, int(x.size), "second differences (Gasser et al. 1986)", first)


def rest_sigma(x: FloatArray) -> SigmaEstimate | None:
    """σ of a still segment about its fitted line, χ²(n − 2) interval; None below 20 samples."""
    x = np.asarray(x, dtype=float)
    if x.size < MIN_SAMPLES:
        return None
    k = np.arange(x.size, dtype=float)
    coef = np.polyfit(k, x, 1)
    e = x - np.polyval(coef, k)
    dof = float(x.size - 2)
    var = float(e @ e) / dof
    lo, hi = _chi2_interval(var, dof) if var > 0 else (0.0, 0.0)
    return SigmaEstimate(math.sqrt(var), lo, hi, dof, int(x.size), "rest segment, about a fitted line")


def pooled(estimates: list[SigmaEstimate]) -> SigmaEstimate | None:
    """The dof-weighted pool of several σ estimates of one channel (variances averaged, dof added)."""
    est = [e for e in estimates if e.dof > 0]
    if not est:
        return None
    if len(est) == 1:
        return est[0]
    dof = sum(e.dof for e in est)
    var = sum(e.dof * e.value**2 for e in est) / dof
    lo, hi = _chi2_interval(var, dof) if var > 0 else (0.0, 0.0)
    n = sum(e.n for e in est)
    return SigmaEstimate(math.sqrt(var), lo, hi, dof, n, f"{est[0].method}, pooled over {len(est)} logs")


def quantum(x: FloatArray) -> float | None:
    """The step of a quantised signal (its values all on a grid of that step), or None when none is visible."""
    v = np.unique(np.asarray(x, dtype=float))
    if v.size < 3:
        return None
    d = np.diff(v)
    q = float(d.min())
    if not q > 0 or q < 1e-12 * max(float(np.abs(v).max()), 1e-300):
        return None
    r = (v - v[0]) / q
    return q if float(np.max(np.abs(r - np.round(r)))) < 1e-3 else None


def allan_deviation(rate: FloatArray, Ts: float, taus: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """Overlapping Allan deviation of ``rate`` sampled at ``Ts`` s (IEEE Std 952-1997, Annex C).

    Parameters
    ----------
    rate : (N,) array
        Rate samples (any unit; the deviation is in the same unit).
    Ts : float
        Sample time, s.
    taus : array, optional
        Averaging times, s (rounded to whole samples); default: about 10 per decade from Ts to N·Ts/9.

    Returns
    -------
    tau, adev : arrays
        The averaging times used, s, and σ_A(τ).
    """
    w = np.asarray(rate, dtype=float)
    n = w.size
    if taus is None:
        m_max = max(1, n // 9)
        ms = np.unique(np.round(np.logspace(0.0, math.log10(m_max), 10 * max(1, round(math.log10(m_max)) + 1))))
    else:
        ms = np.unique(np.maximum(1, np.round(np.asarray(taus, dtype=float) / Ts)))
    ms = ms[(ms >= 1) & (ms <= (n - 1) // 2)].astype(int)
    theta = np.concatenate(([0.0], np.cumsum(w) * Ts))
    adev = np.empty(ms.size)
    for i, m in enumerate(ms):
        d = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
        tau = m * Ts
        adev[i] = math.sqrt(float(d @ d) / (2.0 * tau * tau * d.size))
    return ms * Ts, adev


def adev_interval(adev: float, n: int, m: int) -> tuple[float, float]:
    """95 % interval of an Allan deviation from ``n`` samples at cluster size ``m`` (χ², N/m − 1 dof)."""
    dof = max(n / m - 1.0, 1.0)
    return _chi2_interval(adev * adev, dof)


def rest_mask(rate: FloatArray, Ts: float, *, window_s: float = 0.5, min_rest_s: float = 2.0) -> NDArray[np.bool_]:
    """Samples of ``rate`` in rest segments: runs of windows as quiet as the quietest ones and at their level.

    ``window_s``-long windows whose standard deviation is at most 1.5× the quietest fifth's median and whose
    mean lies within 3 such σ of the quiet windows' median mean; runs shorter than ``min_rest_s`` are dropped.
    Returns a boolean mask (all False when there is no rest segment).
    """
    w = np.asarray(rate, dtype=float)
    k = max(MIN_SAMPLES, round(window_s / Ts))
    nw = w.size // k
    mask = np.zeros(w.size, dtype=bool)
    if nw < 2:
        return mask
    blocks = w[: nw * k].reshape(nw, k)
    sd, mu = blocks.std(axis=1, ddof=1), blocks.mean(axis=1)
    floor = float(np.median(np.sort(sd)[: max(1, nw // 5)]))
    quiet = sd <= 1.5 * floor
    level = float(np.median(mu[quiet]))
    ok = quiet & (np.abs(mu - level) <= 3.0 * floor)
    need = max(1, math.ceil(min_rest_s / (k * Ts)))
    i = 0
    while i < nw:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j < nw and ok[j]:
            j += 1
        if j - i >= need:
            mask[i * k : j * k] = True
        i = j
    return mask


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@dataclass(frozen=True)
class GyroNoise:
    """A gyro channel's noise (rad/s, s). Bias fields are None without a rest segment of ``min_rest_s``."""

    Ts: float
    sigma: SigmaEstimate
    """White σ at the sample rate (rest segment when found, else the whole record)."""
    rest_s: float
    """Length of rest used for bias and Allan deviation, s (0: none found)."""
    avg_s: float
    """Averaging time of :attr:`sigma_avg`, s."""
    sigma_avg: SigmaEstimate | None = None
    """White σ of the rate averaged over ``avg_s`` (means of the longest rest segment, second differences)."""
    bias: float | None = None
    bias_low: float | None = None
    bias_high: float | None = None
    bias_instability: float | None = None
    bias_instability_low: float | None = None
    bias_instability_high: float | None = None
    bias_instability_tau_s: float | None = None
    floor_reached: bool = False
    """Whether σ_A(τ) turns up again after its minimum (else the bias instability is an upper bound)."""
    adev: tuple[tuple[float, float], ...] = ()
    """(τ s, σ_A) of the longest rest segment."""


def gyro_noise(rate: FloatArray, Ts: float, *, avg_s: float = 0.1, min_rest_s: float = 2.0) -> GyroNoise | None:
    """White σ, bias, σ averaged over ``avg_s`` and bias instability of a gyro record (module doc).

    None when the record has fewer than 20 samples.
    """
    w = np.asarray(rate, dtype=float)
    whole = white_sigma(w)
    if whole is None:
        return None
    mask = rest_mask(w, Ts, min_rest_s=min_rest_s)
    runs = _runs(mask)
    if not runs:
        return GyroNoise(Ts=Ts, sigma=whole, rest_s=0.0, avg_s=avg_s)
    a, b = max(runs, key=lambda r: r[1] - r[0])
    seg = w[a:b]
    sigma = white_sigma(seg) or whole
    rest = w[mask]
    nb = max(2, min(20, rest.size // max(1, round(1.0 / Ts))))
    means = np.array([c.mean() for c in np.array_split(rest, nb)])
    bias = float(rest.mean())
    half = float(stats.t.ppf(0.5 + LEVEL / 2.0, nb - 1)) * float(means.std(ddof=1)) / math.sqrt(nb)
    q = max(1, round(avg_s / Ts))
    avg = white_sigma(seg[: seg.size // q * q].reshape(-1, q).mean(axis=1)) if seg.size // q >= MIN_SAMPLES else None
    tau, adev = allan_deviation(seg, Ts)
    i = int(np.argmin(adev))
    m = round(tau[i] / Ts)
    lo, hi = adev_interval(float(adev[i]), seg.size, m)
    return GyroNoise(
        Ts=Ts,
        sigma=sigma,
        rest_s=float(seg.size * Ts),
        avg_s=avg_s,
        sigma_avg=avg,
        bias=bias,
        bias_low=bias - half,
        bias_high=bias + half,
        bias_instability=float(adev[i]) / BIAS_INSTABILITY_FACTOR,
        bias_instability_low=lo / BIAS_INSTABILITY_FACTOR,
        bias_instability_high=hi / BIAS_INSTABILITY_FACTOR,
        bias_instability_tau_s=float(tau[i]),
        floor_reached=i < adev.size - 1,
        adev=tuple((float(t), float(s)) for t, s in zip(tau, adev, strict=True)),
    )
