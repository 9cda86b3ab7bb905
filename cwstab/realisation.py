"""Discrete state-space realisations with named signals, and the one routine that interconnects them.

python-control's conventions: ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k) + D u(k)`` with named inputs,
outputs and states and the sample time ``dt``; :func:`interconnect` joins systems as
``control.interconnect`` does when no connection list is given — an input is fed by the output of the
same name, every other input is an external input of the result (or grounded, when ``inputs`` is
given and does not list it). It works on numpy arrays, because the sweep's stability verdict
interconnects thousands of plants at once: each matrix may carry leading batch dimensions
(``(N, nx, nx)``), broadcast across the systems. :meth:`Realisation.to_control` gives the
``control.StateSpace`` of an unbatched one.

Each controller and estimator family exposes its linear part as a :class:`Realisation` (docs/design.md,
"The linear loop"); the design review's and the sweep's loop matrices are the closed loop of a plant's
realisation with a controller's, made here.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.errors import DesignError
from cwstab.validate import FloatArray

IntArray = np.ndarray[tuple[int], np.dtype[np.intp]]


@dataclass(frozen=True, eq=False)
class Realisation:
    """``x⁺ = A x + B u``, ``y = C x + D u`` at sample time ``dt``, with named signals.

    Attributes
    ----------
    A, B, C, D : arrays
        ``(..., nx, nx)``, ``(..., nx, nu)``, ``(..., ny, nx)``, ``(..., ny, nu)``; leading dimensions are a batch.
    inputs, outputs, states : tuple of str
        Signal names (python-control's ``inputs=``, ``outputs=``, ``states=``); outputs are unique.
    dt : float
        Sample time, s.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]
    dt: float

    def __post_init__(self) -> None:
        nx, nu, ny = len(self.states), len(self.inputs), len(self.outputs)
        for what, M, shape in (("A", self.A, (nx, nx)), ("B", self.B, (nx, nu)), ("C", self.C, (ny, nx))):
            if M.shape[-2:] != shape:
                raise DesignError(f"realisation {what}: expected shape (..., {shape[0]}, {shape[1]}), got {M.shape}")
        if self.D.shape[-2:] != (ny, nu):
            raise DesignError(f"realisation D: expected shape (..., {ny}, {nu}), got {self.D.shape}")
        if len(set(self.outputs)) != ny:
            raise DesignError(f"realisation outputs: expected unique names, got {self.outputs}")

    def to_control(self) -> Any:
        """The ``control.StateSpace`` of an unbatched realisation, with its signal names."""
        import control  # slow to import: only when asked for

        if self.A.ndim != 2:
            raise DesignError(f"realisation: a batch of shape {self.A.shape[:-2]} has no single StateSpace")
        return control.ss(
            self.A, self.B, self.C, self.D, dt=self.dt, inputs=list(self.inputs), outputs=list(self.outputs),
            states=list(self.states),
        )  # fmt: skip


def static_gain(D: FloatArray, inputs: Sequence[str], outputs: Sequence[str], dt: float) -> Realisation:
    """A system without states, ``y = D u``."""
    D = np.atleast_2d(np.asarray(D, dtype=float))
    nu, ny = len(inputs), len(outputs)
    return Realisation(np.zeros((0, 0)), np.zeros((0, nu)), np.zeros((ny, 0)), D, tuple(inputs), tuple(outputs), (), dt)


def _block_diag(blocks: list[FloatArray], rows: list[int], cols: list[int]) -> FloatArray:
    batch = np.broadcast_shapes(*(b.shape[:-2] for b in blocks))
    out = np.zeros((*batch, sum(rows), sum(cols)))
    r = c = 0
    for b, nr, nc in zip(blocks, rows, cols, strict=True):
        out[..., r : r + nr, c : c + nc] = b
        r, c = r + nr, c + nc
    return out


def _add_product(out: FloatArray, a: FloatArray, b: FloatArray, rows: IntArray) -> None:
    """``out += a @ b`` in place, ``rows`` the nonzero rows of an unbatched ``b`` (the inputs fed back).

    A stack times one matrix: each nonzero row of ``b`` is one broadcast multiply-add over the stack, in the
    order of the rows (numpy's stacked matmul is slow on small blocks, and most of ``b`` is zero).
    """
    if b.ndim != 2:
        out += a @ b
        return
    batch_axes = tuple(range(a.ndim - 2))
    for k in rows:
        col = a[..., :, k]
        hit = np.flatnonzero(np.any(col != 0.0, axis=batch_axes)) if batch_axes else np.flatnonzero(col)
        if hit.size == col.shape[-1]:
            out += col[..., None] * b[k]
        elif hit.size:  # a plant's input reaches a few of its states only
            out[..., hit, :] += col[..., hit, None] * b[k]


def _nonzero_rows(M: FloatArray, nus: list[int]) -> list[IntArray]:
    """Per system (its ``nus`` rows of ``M`` in turn), the indices of its nonzero rows (all, when ``M`` is batched)."""
    out: list[IntArray] = []
    u0 = 0
    for nu in nus:
        block = M[..., u0 : u0 + nu, :]
        out.append(
            np.flatnonzero(np.any(block != 0.0, axis=tuple(i for i in range(block.ndim) if i != block.ndim - 2)))
        )
        u0 += nu
    return out


def _loop_inverse(DS: FloatArray) -> FloatArray:
    """``(I − DS)⁻¹``: the finite Neumann sum when the feed-through has no algebraic loop (exact), else solved."""
    n = DS.shape[-1]
    eye = np.broadcast_to(np.eye(n), DS.shape)
    K, P = eye.copy(), eye.copy()
    for _ in range(n):
        P = P @ DS
        if not P.any():
            return K
        K = K + P
    try:
        return np.asarray(np.linalg.inv(eye - DS), dtype=float)
    except np.linalg.LinAlgError:
        raise DesignError("interconnect: the direct feed-through forms a singular algebraic loop") from None


@dataclass(frozen=True, eq=False)
class _Wiring:
    """What the names, C and D matrices fix: ``u = S K (C x + D T w) + T w``, ``y_kept = P K (C x + D T w)``."""

    ext: tuple[str, ...]
    keep: tuple[str, ...]
    nxs: list[int]
    nus: list[int]
    nys: list[int]
    SKC: FloatArray
    TSKDT: FloatArray
    PKC: FloatArray
    PKDT: FloatArray
    nz_SKC: list[IntArray]
    nz_TSKDT: list[IntArray]


_WIRING: dict[object, _Wiring] = {}
"""The wiring of recent interconnections by their names, C and D (the margins' bisections repeat one; only the
plants' A and B change)."""


def _wiring(systems: Sequence[Realisation], inputs: Sequence[str] | None, outputs: Sequence[str] | None) -> _Wiring:
    y_names = [n for s in systems for n in s.outputs]
    if len(set(y_names)) != len(y_names):
        raise DesignError(f"interconnect: output names must be unique, got {y_names}")
    u_names = [n for s in systems for n in s.inputs]
    free = list(dict.fromkeys(n for n in u_names if n not in y_names))
    ext = free if inputs is None else list(inputs)
    bad = [n for n in ext if n not in free]
    if bad:
        raise DesignError(f"interconnect: {bad} are not unconnected inputs (those are {free})")
    keep = y_names if outputs is None else list(outputs)
    missing = [n for n in keep if n not in y_names]
    if missing:
        raise DesignError(f"interconnect: no output named {missing}")
    nxs, nus, nys = ([len(getattr(s, a)) for s in systems] for a in ("states", "inputs", "outputs"))
    D = _block_diag([s.D for s in systems], nys, nus)
    S = np.zeros((len(u_names), len(y_names)))  # u = S y + T w
    T = np.zeros((len(u_names), len(ext)))
    for i, n in enumerate(u_names):
        if n in y_names:
            S[i, y_names.index(n)] = 1.0
        elif n in ext:
            T[i, ext.index(n)] = 1.0
    K = _loop_inverse(D @ S)  # y = K (C x + D T w)
    P = np.zeros((len(keep), len(y_names)))
    P[np.arange(len(keep)), [y_names.index(n) for n in keep]] = 1.0
    SK, DT = S @ K, D @ T
    C = _block_diag([s.C for s in systems], nys, nxs)
    SKC, TSKDT = SK @ C, T + SK @ DT
    return _Wiring(
        tuple(ext), tuple(keep), nxs, nus, nys, SKC, TSKDT, P @ K @ C, P @ K @ DT,
        _nonzero_rows(SKC, nus), _nonzero_rows(TSKDT, nus),
    )  # fmt: skip


def interconnect(
    systems: Sequence[Realisation], inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None
) -> Realisation:
    """Join ``systems`` by signal name (an input takes the output of its name) and close every loop.

    Parameters
    ----------
    systems : sequence of Realisation
        At one sample time; output names unique across them. The state is theirs, stacked in order.
    inputs : sequence of str, optional
        The external inputs kept, in this order (unconnected inputs not listed are grounded); by default
        every unconnected input, in order of first appearance.
    outputs : sequence of str, optional
        The outputs kept, by name, in this order; by default all of them.

    Returns
    -------
    Realisation
        The closed interconnection (batched when any system is).
    """
    dt = systems[0].dt
    if any(not math.isclose(s.dt, dt, rel_tol=0.0, abs_tol=1e-12) for s in systems):
        raise DesignError(f"interconnect: expected one sample time, got {[s.dt for s in systems]}")
    key = (
        tuple((s.inputs, s.outputs, s.C.shape, s.C.tobytes(), s.D.shape, s.D.tobytes()) for s in systems),
        None if inputs is None else tuple(inputs),
        None if outputs is None else tuple(outputs),
    )
    w = _WIRING.get(key)
    if w is None:
        w = _wiring(systems, inputs, outputs)
        if len(_WIRING) >= 64:
            _WIRING.clear()
        _WIRING[key] = w
    SKC, TSKDT = w.SKC, w.TSKDT  # u = SKC x + TSKDT w
    # x⁺ = A x + B u, system by system (its rows of the block-diagonal B only: the products skip the zeros)
    batch = np.broadcast_shapes(*(b.shape[:-2] for s in systems for b in (s.A, s.B)), SKC.shape[:-2])
    nx = sum(w.nxs)
    A = np.zeros((*batch, nx, nx))
    B = np.zeros((*batch, nx, len(w.ext)))
    x0 = u0 = 0
    for i, (s, nxi, nui) in enumerate(zip(systems, w.nxs, w.nus, strict=True)):
        rows, cols = slice(x0, x0 + nxi), slice(u0, u0 + nui)
        if s.A.ndim == 2 and s.B.ndim == 2 and SKC.ndim == 2:  # an unbatched system: its rows once, then broadcast
            block = s.B @ SKC[cols]
            block[:, rows] += s.A
            A[..., rows, :] = block
            B[..., rows, :] = s.B @ TSKDT[cols]
        else:
            A[..., rows, rows] = s.A
            _add_product(A[..., rows, :], s.B, SKC[..., cols, :], w.nz_SKC[i])
            _add_product(B[..., rows, :], s.B, TSKDT[..., cols, :], w.nz_TSKDT[i])
        x0, u0 = x0 + nxi, u0 + nui
    return Realisation(
        A=A,
        B=B,
        C=w.PKC,
        D=w.PKDT,
        inputs=w.ext,
        outputs=w.keep,
        states=tuple(n for s in systems for n in s.states),
        dt=dt,
    )


def command(j: int) -> str:
    """Name of the command sent ``j`` samples ago: ``tau_m`` (this sample's) or ``tau_m[k-j]``."""
    return "tau_m" if j == 0 else f"tau_m[k-{j}]"


@functools.lru_cache(maxsize=64)
def past_commands(n: int) -> tuple[str, ...]:
    """The names ``tau_m[k-1]`` … ``tau_m[k-n]``."""
    return tuple(command(j) for j in range(1, n + 1))


def commands_read(r: Realisation) -> int:
    """How many past commands ``r`` reads (the largest ``j`` of its inputs ``tau_m[k-j]``; 0 for none)."""
    return _commands_read(r.inputs)


@functools.lru_cache(maxsize=64)
def _commands_read(inputs: tuple[str, ...]) -> int:
    js = [int(n[len("tau_m[k-") : -1]) for n in inputs if n.startswith("tau_m[k-") and n.endswith("]")]
    return max(js, default=0)


def command_buffer(n: int, dt: float) -> Realisation:
    """The commands already sent: input ``tau_m``, states and outputs ``tau_m[k-1]`` … ``tau_m[k-n]`` (a shift)."""
    names = past_commands(n)
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    return Realisation(A, B, np.eye(n), np.zeros((n, 1)), ("tau_m",), names, names, dt)
