"""Q as one FIR per lifted channel: the taps the SOCP of :mod:`cwstab.limit.causal` chooses, and its matrices.

With channels c (each :class:`~cwstab.limit.lifting.Channel` lifted into ``ratio`` control-rate channels) the
torque is ``u = Σ_c q_c ∗ (d_c + n_c)`` (d_c the channel's response to the wind alone, n_c its white noise of
σ_c), so on the model

* the deterministic torque ``Σ_c q_c ∗ d_c`` and tip ``arm·(d + h ∗ Σ_c q_c ∗ d_c)`` are linear in the taps;
* the torque chatter is ``sqrt(Σ_c σ_c² ‖q_c‖²)`` and the tip's noise RMS ``arm·sqrt(Σ_c σ_c² ‖h ∗ q_c‖²)``.

Taps per lifted FIR (:class:`TapLayout`, decision: the SOCP stays near today's size). The control-rate angle
(phase 0 of an angle channel: the sample at t_k) has ``n_taps`` taps, as today; every other lifted FIR — an
angle's intersample phases 1 … r−1 and every phase of a rate channel — has ``n_fast`` (the recent past: what
detection needs; the long tail that holds a steady wind is the control-rate angle's). The class holds every
controller of the control-rate angle set (the others at zero), so adding a channel never raises the limit; it is
a bound over this class, above (never below) the limit with full-length FIRs on every lifted channel. A rate
channel's FIRs together have zero DC gain (``Σ`` of all its taps = 0, :attr:`MultiChannel.dc_rows`): a constant
gyro bias then moves no torque.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.limit.lifting import Channel, ExactSampler, channel_samples
from cwstab.limit.lifting import responses as angle_responses
from cwstab.model import RollModel
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray


def toeplitz(x: FloatArray, cols: int) -> FloatArray:
    """Lower-triangular convolution matrix: ``(T @ q)[i] = Σ_j x[i−j] q[j]`` for the first ``cols`` taps."""
    m = x.size
    T = np.zeros((m, cols))
    for j in range(min(cols, m)):
        T[j:, j] = x[: m - j]
    return T


@dataclass(frozen=True)
class TapLayout:
    """The taps of one channel's ``ratio`` lifted FIRs (see the module docstring)."""

    kind: str
    ratio: int
    n_taps: int
    n_fast: int

    @property
    def lengths(self) -> tuple[int, ...]:
        """Taps of each phase's FIR."""
        return tuple(self.n_taps if (self.kind == "angle" and j == 0) else self.n_fast for j in range(self.ratio))

    @property
    def size(self) -> int:
        """Free taps."""
        return sum(self.lengths)

    def basis(self) -> list[FloatArray]:
        """Per phase j the (n_taps × size) 0/1 matrix with ``q_j = E_j z`` (``q_j`` padded to n_taps)."""
        out, s = [], 0
        for L in self.lengths:
            E = np.zeros((self.n_taps, self.size))
            E[:L, s : s + L] = np.eye(L)
            out.append(E)
            s += L
        return out


class MultiChannel:
    """The lifted channels of one sensor set and the SOCP's matrices over their free taps ``z``.

    Parameters
    ----------
    channels : sequence of Channel
        The measured channels.
    model, settings : RollModel, Settings
        The plant and Ts, ``sim.substeps``, ``wing.arm_m``.
    n_taps : int
        Taps per lifted FIR (one per Ts).
    n_fast : int
        Free taps per phase of a channel lifted more than once.
    h : array
        The roll's sampled response to one 1 N·m pulse (rad), at least ``n_taps`` long.
    """

    def __init__(
        self,
        channels: Sequence[Channel],
        model: RollModel,
        settings: Settings,
        n_taps: int,
        n_fast: int,
        h: FloatArray,
    ) -> None:
        self.channels = tuple(channels)
        self.model, self.settings = model, settings
        self.Ts = settings.mpc.Ts
        self.n_taps = n_taps
        self.layouts = [TapLayout(c.kind, c.ratio, n_taps, min(n_fast, n_taps)) for c in self.channels]
        self.sizes = [lay.size for lay in self.layouts]
        self.size = int(sum(self.sizes))
        self.starts = np.r_[0, np.cumsum(self.sizes)[:-1]].astype(int)
        self._bases = [lay.basis() for lay in self.layouts]
        self._sampler = ExactSampler(model, settings)
        self.names = tuple(f"{c.name}[{j}]" if c.ratio > 1 else c.name for c in self.channels for j in range(c.ratio))
        w = np.zeros(self.size)
        for c, s, E in zip(self.channels, self.starts, self._bases, strict=True):
            mult = sum(Ej.sum(axis=0) for Ej in E)  # lifted FIRs each free tap appears in
            w[s : s + E[0].shape[1]] = c.sigma * np.sqrt(mult)
        self.chatter_w = w
        """Chatter = ``‖chatter_w ∘ z‖`` (N·m for z in N·m per channel unit)."""
        G = toeplitz(h[: max(h.size, n_taps)], n_taps)
        Gh = G.T @ G
        blocks = []
        for c, E in zip(self.channels, self._bases, strict=True):
            M = np.zeros((E[0].shape[1], E[0].shape[1]))
            for Ej in E:
                M += Ej.T @ Gh @ Ej
            M *= c.sigma**2
            lam, V = np.linalg.eigh(0.5 * (M + M.T))
            keep = lam > 1e-14 * max(float(lam.max()), 1e-300)
            blocks.append((np.sqrt(lam[keep])[:, None] * V[:, keep].T, E[0].shape[1]))
        rows = sum(b.shape[0] for b, _ in blocks)
        L = np.zeros((rows, self.size))
        r0 = 0
        for (b, _), s in zip(blocks, self.starts, strict=True):
            L[r0 : r0 + b.shape[0], s : s + b.shape[1]] = b
            r0 += b.shape[0]
        self.tip_noise = L
        """Tip noise RMS = ``arm·‖tip_noise @ z‖`` (rad per unit z, times arm)."""
        dc = []
        for c, s, E in zip(self.channels, self.starts, self._bases, strict=True):
            if c.kind == "rate":
                row = np.zeros(self.size)
                row[s : s + E[0].shape[1]] = sum(Ej.sum(axis=0) for Ej in E)
                dc.append(row)
        self.dc_rows = np.array(dc).reshape(len(dc), self.size)
        """Rows whose product with z is each rate channel's DC gain (all its lifted taps summed)."""

    def responses(self, scenario: Scenario | None, n: int) -> list[list[FloatArray]]:
        """Per channel, per phase: the lifted channel's samples (wind of ``scenario`` alone, or one pulse)."""
        out = []
        for c in self.channels:
            if c.is_plain_angle:  # today's sampled roll, bit for bit
                out.append([angle_responses(self.model, self.settings, scenario, n)])
                continue
            out.append(
                [channel_samples(self._sampler, self.settings, c.kind, o, scenario, n) for o in c.offsets(self.Ts)]
            )
        return out

    def design(self, per_phase: Sequence[Sequence[FloatArray]]) -> FloatArray:
        """``(n × size)`` matrix ``A`` with ``A z = Σ_c x_c ∗ q_c`` for signals ``x_c`` per channel and phase."""
        n = per_phase[0][0].size
        A = np.zeros((n, self.size))
        for xs, s0, lay in zip(per_phase, self.starts, self.layouts, strict=True):
            s = int(s0)
            for x, L in zip(xs, lay.lengths, strict=True):
                A[:, s : s + L] = toeplitz(x, L)
                s += L
        return A

    def lifted(self, z: FloatArray) -> FloatArray:
        """The taps of every lifted FIR, ``(len(names), n_taps)`` (N·m per rad or per rad/s)."""
        rows: list[FloatArray] = []
        for s, E in zip(self.starts, self._bases, strict=True):
            rows.extend(Ej @ z[s : s + Ej.shape[1]] for Ej in E)
        return np.asarray(np.vstack(rows), dtype=np.float64)
