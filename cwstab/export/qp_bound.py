"""How many DAQP iterations can one step of the constrained MPC need? Measured over sampled states.

The QP of a step depends on the controller state only through ``z = (θ̂, θ̂', τm(k−1) … τm(k−n))``
and the fed-forward wind estimate τf (``F = Φ z + γ τf``, bounds shifted by τf). The states are

* every state the controller met in closed loop on the compare scenarios (Python controller,
  DAQP path), and
* ``n_box`` states drawn uniformly from a box around them: each coordinate's range over the
  scenarios, widened by ``widen`` times the range on each side (the buffered commands clipped to
  ±τmax, the only values they can take).

Each QP is solved by DAQP from a cold start (empty working set: the worst start; in flight the
controller warm-starts from the previous step's working set), and the iteration counts are
summarised. The exported cap (``[mpc] qp_iter_cap``) must exceed the worst count found with a
margin; a solve that reaches it is a counted fallback to the saturated explicit law.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.qp_daqp import DaqpQP, daqp_matrices, daqp_vectors
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios
from cwstab.validate import FloatArray

CAP_MARGIN = 2.0
"""The cap must be at least this many times the worst count found."""


@dataclass(frozen=True)
class IterationBound:
    """Iteration counts of cold-started DAQP solves over sampled states.

    Attributes
    ----------
    n_states : int
        States evaluated (scenario states + box samples).
    n_scenario_states : int
        Of which from the closed-loop scenario runs.
    worst : int
        Largest iteration count.
    worst_scenarios : int
        Largest count over the scenario states alone.
    p99, median : float
        Percentiles over all states.
    failures : int
        Solves that did not end optimal (exit flag <= 0).
    cap : int
        The design's iteration cap.
    widen : float
        Box widening factor.
    """

    n_states: int
    n_scenario_states: int
    worst: int
    worst_scenarios: int
    p99: float
    median: float
    failures: int
    cap: int
    widen: float

    @property
    def cap_ok(self) -> bool:
        """The cap covers the worst count with :data:`CAP_MARGIN`."""
        return self.cap >= CAP_MARGIN * self.worst

    def to_dict(self) -> dict[str, object]:
        """Plain data (for JSON)."""
        return {
            "n_states": self.n_states,
            "n_scenario_states": self.n_scenario_states,
            "worst_iterations": self.worst,
            "worst_iterations_scenarios": self.worst_scenarios,
            "p99_iterations": self.p99,
            "median_iterations": self.median,
            "failed_solves": self.failures,
            "iteration_cap": self.cap,
            "cap_margin_required": CAP_MARGIN,
            "cap_ok": self.cap_ok,
            "box_widen": self.widen,
        }


class _RecordingQP:
    """The DAQP path, recording the state ``(x̂[:2], buffer, τf)`` of every QP the controller hands it."""

    def __init__(self, design: EstimationMPCDesign) -> None:
        self.inner = DaqpQP(design.qp)
        self.rows: list[FloatArray] = []
        self.ctrl: EstimationMPC | None = None

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        assert self.ctrl is not None
        est = self.ctrl.estimator
        self.rows.append(np.concatenate([est.x_hat[:2], est.commands, [tau_w_hat]]))
        return self.inner.solve(F, tau_w_hat)


def scenario_states(design: EstimationMPCDesign, settings: Settings) -> FloatArray:
    """``(z, τf)`` rows of every QP the constrained controller solved on the compare scenarios (Python plant)."""
    rows: list[FloatArray] = []
    for sc in select_scenarios(settings):
        rec = _RecordingQP(design)
        ctrl = EstimationMPC(design, rec)
        rec.ctrl = ctrl
        simulate(ctrl, make_plant(design.model, settings, design.Ts), sc, settings)
        rows.extend(rec.rows)
    return np.array(rows)


def box_states(states: FloatArray, n: int, widen: float, tau_max: float, n_buffer: int, seed: int = 0) -> FloatArray:
    """``n`` states uniform in the box of ``states`` widened by ``widen`` × range per side."""
    lo, hi = states.min(axis=0), states.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    lo, hi = lo - widen * span, hi + widen * span
    buf = slice(2, 2 + n_buffer)
    lo[buf] = np.maximum(lo[buf], -tau_max)
    hi[buf] = np.minimum(hi[buf], tau_max)
    rng = np.random.default_rng(seed)
    return np.asarray(lo + (hi - lo) * rng.random((n, states.shape[1])), dtype=float)


def cold_iterations(design: EstimationMPCDesign, states: FloatArray) -> tuple[np.ndarray, int]:
    """DAQP iterations of a cold-started solve for each ``(z, τf)`` row; and the number of failed solves."""
    qp = design.qp
    H, A = daqp_matrices(qp)
    Phi, gamma = design.mpc.Phi, design.mpc.gamma
    sense = np.zeros(H.shape[0] + A.shape[0], dtype=np.int32)
    its = np.empty(len(states), dtype=np.int64)
    failed = 0
    F_all = states[:, :-1] @ Phi.T + np.outer(states[:, -1], gamma)
    for k, (F, tf) in enumerate(zip(F_all, states[:, -1], strict=True)):
        f, bu, bl = daqp_vectors(qp, F, float(tf))
        _x, _fval, flag, info = daqp.solve(H, f, A, bu, bl, sense)
        its[k] = int(info["iterations"])
        failed += int(flag <= 0)
    return its, failed


def iteration_bound(
    design: EstimationMPCDesign, settings: Settings, *, n_box: int = 100_000, widen: float = 0.5, seed: int = 0
) -> IterationBound:
    """Sample the scenario states and a box around them; summarise DAQP's cold-start iteration counts."""
    sc = scenario_states(design, settings)
    box = box_states(sc, n_box, widen, design.tau_max, design.dm.n_buffer, seed)
    its_sc, fail_sc = cold_iterations(design, sc)
    its_box, fail_box = cold_iterations(design, box)
    its = np.concatenate([its_sc, its_box])
    return IterationBound(
        n_states=len(its),
        n_scenario_states=len(its_sc),
        worst=int(its.max()),
        worst_scenarios=int(its_sc.max()),
        p99=float(np.percentile(its, 99)),
        median=float(np.median(its)),
        failures=fail_sc + fail_box,
        cap=int(design.qp.iter_cap),
        widen=widen,
    )


def design_md_section(design: EstimationMPCDesign, settings: Settings, *, sample: bool) -> str:
    """The constrained QP's size and solve bound as a Markdown section of design.md.

    With ``sample`` the iteration count is measured (:func:`iteration_bound`, ≈ 4 s: done by
    ``cwstab design --target``); without, the section states the QP and the exported cap only.
    """
    qp = design.qp
    m = settings.mpc
    blocks = ", ".join(map(str, m.horizon_blocks)) or "none (every move free)"
    n = qp.n_v + qp.n_c
    lines = [
        "## The constrained QP on the target",
        "",
        (
            f"Move blocking: {blocks} ({qp.n_v} free moves over Np = {qp.Np}); soft output bound on the first "
            f"{qp.n_c} predicted outputs. DAQP problem: {n} variables, {n + 2 * qp.n_c} constraints ({n} simple "
            f"bounds). Iteration cap {qp.iter_cap} (`[mpc] qp_iter_cap`); a solve that reaches it is a counted "
            "fallback to the saturated explicit law."
        ),
    ]
    if sample:
        b = iteration_bound(design, settings)
        verdict = "covers it" if b.cap_ok else f"does NOT cover it with the margin of {CAP_MARGIN:g}"
        lines += [
            "",
            (
                f"DAQP iterations from a cold start over {b.n_states} sampled states ({b.n_scenario_states} met on "
                f"the compare scenarios, the rest uniform in their box widened by {b.widen:g}× the range): worst "
                f"{b.worst} (scenarios: {b.worst_scenarios}), p99 {b.p99:g}, median {b.median:g}, failed solves "
                f"{b.failures}. The cap {b.cap} {verdict}."
            ),
        ]
    return "\n".join(lines) + "\n"
