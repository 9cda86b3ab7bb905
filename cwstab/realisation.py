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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.errors import DesignError
from cwstab.validate import FloatArray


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
    if any(not np.isclose(s.dt, dt, rtol=0.0, atol=1e-12) for s in systems):
        raise DesignError(f"interconnect: expected one sample time, got {[s.dt for s in systems]}")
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
    A = _block_diag([s.A for s in systems], nxs, nxs)
    B = _block_diag([s.B for s in systems], nxs, nus)
    C = _block_diag([s.C for s in systems], nys, nxs)
    D = _block_diag([s.D for s in systems], nys, nus)
    S = np.zeros((len(u_names), len(y_names)))  # u = S y + T w
    T = np.zeros((len(u_names), len(ext)))
    for i, n in enumerate(u_names):
        if n in y_names:
            S[i, y_names.index(n)] = 1.0
        elif n in ext:
            T[i, ext.index(n)] = 1.0
    K = _loop_inverse(D @ S)  # y = K (C x + D T w)
    SK = S @ K
    P = np.zeros((len(keep), len(y_names)))
    P[np.arange(len(keep)), [y_names.index(n) for n in keep]] = 1.0
    DT = D @ T
    return Realisation(
        A=A + B @ (SK @ C),
        B=B @ T + B @ (SK @ DT),
        C=P @ K @ C,
        D=P @ K @ DT,
        inputs=tuple(ext),
        outputs=tuple(keep),
        states=tuple(n for s in systems for n in s.states),
        dt=dt,
    )


def command(j: int) -> str:
    """Name of the command sent ``j`` samples ago: ``tau_m`` (this sample's) or ``tau_m[k-j]``."""
    return "tau_m" if j == 0 else f"tau_m[k-{j}]"


def commands_read(r: Realisation) -> int:
    """How many past commands ``r`` reads (the largest ``j`` of its inputs ``tau_m[k-j]``; 0 for none)."""
    js = [int(n[len("tau_m[k-") : -1]) for n in r.inputs if n.startswith("tau_m[k-") and n.endswith("]")]
    return max(js, default=0)


def command_buffer(n: int, dt: float) -> Realisation:
    """The commands already sent: input ``tau_m``, states and outputs ``tau_m[k-1]`` … ``tau_m[k-n]`` (a shift)."""
    names = tuple(command(j) for j in range(1, n + 1))
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    return Realisation(A, B, np.eye(n), np.zeros((n, 1)), ("tau_m",), names, names, dt)
