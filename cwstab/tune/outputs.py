"""From the finished trials to the tuning directory: pareto.csv, trials.csv, pareto.png, chosen.toml, tune.md."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cwstab.artifacts.tune import CHOSEN_FILE, PARAM_COLUMNS, PARETO_FILE, TRIALS_FILE, chosen_toml, rows_csv
from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import robustness_grid
from cwstab.fileio import staged_dir
from cwstab.limit import MIN_PEAK_FOR_RATIO_M, LimitResult, scenario_limit
from cwstab.model import RollModel
from cwstab.simulate.scenarios import select_scenarios
from cwstab.tune.evaluate import Evaluator, TuningGrid
from cwstab.tune.study import TrialRecord, choose, chosen_settings, pareto_front

FIGURE_FILE = "pareto.png"
TUNE_MD = "tune.md"


@dataclass(frozen=True, eq=False)
class TuneSummary:
    """What the tuning directory holds, as data."""

    trials: tuple[TrialRecord, ...]
    front: tuple[TrialRecord, ...]
    default: TrialRecord | None
    chosen: TrialRecord
    chosen_settings: Settings
    limits: dict[str, LimitResult]
    grid: TuningGrid
    stress_unstable: dict[str, tuple[int, int]]
    """``"chosen"``/``"default"`` → (unstable plants, plants) on the ±30 % review grid."""
    ensemble_check: dict[str, float]
    """``"chosen"``/``"default"`` → not-settled fraction on the full ensemble."""


def ratios(attrs: dict[str, Any], limits: dict[str, LimitResult]) -> tuple[float, float]:
    """(worst settle ratio, worst peak ratio) to the limit over the scenarios with a positive limit."""
    sr, pr = [], []
    for sc, lim in limits.items():
        s = attrs.get("settle_s", {}).get(sc)
        p = attrs.get("peak_m", {}).get(sc)
        if s is not None and lim.settling_time_s > 0 and math.isfinite(lim.settling_time_s):
            sr.append(float(s) / lim.settling_time_s)
        if p is not None and lim.peak_tip_m >= MIN_PEAK_FOR_RATIO_M:  # a gust the oracle cancels: no peak ratio
            pr.append(float(p) / lim.peak_tip_m)
    return (max(sr) if sr else math.nan, max(pr) if pr else math.nan)


def row(t: TrialRecord, limits: dict[str, LimitResult]) -> dict[str, Any]:
    """One pareto.csv / trials.csv row."""
    sr, pr = ratios(t.attrs, limits)
    out: dict[str, Any] = {
        "trial": t.number,
        "is_default": t.is_default,
        "worst_settle_s": t.values[0],
        "chatter_Nm": t.values[1],
        "grid_worst_radius": t.attrs.get("grid_worst_radius", math.nan),
        "grid_unstable": int(t.attrs.get("grid_unstable", -1)),
        "not_settled_frac": t.attrs.get("not_settled_frac", math.nan),
        "settle_ratio": sr,
        "peak_ratio": pr,
    }
    for c in PARAM_COLUMNS:
        out[c] = t.params.get(c, "")
    out.update({c: v for c, v in t.params.items() if c not in PARAM_COLUMNS})  # another structure's (gust_tau_s)
    return out


def summarise(
    trials: Sequence[TrialRecord], model: RollModel, settings: Settings, evaluator: Evaluator, *, check_samples: int
) -> TuneSummary:
    """Front, chosen design, limits and the stress checks (±30 % grid; the ensemble at ``check_samples``)."""
    front = pareto_front(trials)
    default = next((t for t in trials if t.is_default), None)
    chosen = choose(trials, front, default, settings.tune.chatter_factor)
    limits = {sc.name: scenario_limit(model, settings, sc, 0.0) for sc in evaluator.scenarios}
    stress: dict[str, tuple[int, int]] = {}
    ens: dict[str, float] = {}
    checker = evaluator
    if check_samples != settings.tune.ensemble_samples:
        big = dataclasses.replace(settings, tune=dataclasses.replace(settings.tune, ensemble_samples=check_samples))
        checker = Evaluator(model, big, evaluator.stderr)
    for label, t in (("chosen", chosen), ("default", default)):
        if t is None:
            continue
        s = chosen_settings(settings, t)
        design = design_estimation_mpc(model, s)
        g = robustness_grid(design)
        stress[label] = (g.n_unstable, int(g.radius.size))
        ens[label] = checker.not_settled(design, s)
    return TuneSummary(
        trials=tuple(trials),
        front=tuple(front),
        default=default,
        chosen=chosen,
        chosen_settings=chosen_settings(settings, chosen),
        limits=limits,
        grid=evaluator.grid,
        stress_unstable=stress,
        ensemble_check=ens,
    )


def pareto_figure(summary: TuneSummary) -> Any:
    """Settle time against chatter: every feasible trial, the front coloured by the grid's worst radius."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    # the axes show the designs worth comparing: up to 3× the default's worst settle and 4× its chatter (or the
    # front, if it reaches further); a trial beyond is drawn on the edge (open triangle) and counted in the title
    ref = summary.default if summary.default is not None else summary.chosen
    front_x = [t.values[1] for t in summary.front] or [ref.values[1]]
    front_y = [t.values[0] for t in summary.front] or [ref.values[0]]
    ymax = 1.05 * max(3.0 * ref.values[0], *front_y)
    xmax = 1.05 * max(4.0 * ref.values[1], *front_x)
    outside = 0

    def clip(ts: list[Any]) -> tuple[list[float], list[float], list[float], list[float]]:
        nonlocal outside
        xs, ys, ox, oy = [], [], [], []
        for t in ts:
            x, y = float(t.values[1]), float(t.values[0])
            if x <= xmax and y <= ymax:
                xs.append(x)
                ys.append(y)
            else:
                outside += 1
                ox.append(min(x, xmax))
                oy.append(min(y, ymax))
        return xs, ys, ox, oy

    for ts, colour, size, label in (
        ([t for t in summary.trials if not t.feasible], "0.85", 10, "infeasible"),
        ([t for t in summary.trials if t.feasible], "0.55", 12, "feasible"),
    ):
        xs, ys, ox, oy = clip(ts)
        if xs:
            ax.scatter(xs, ys, s=size, c=colour, label=label)
        if ox:
            ax.scatter(ox, oy, s=size + 8, marker="^", facecolors="none", edgecolors=colour)
    fr = sorted(summary.front, key=lambda t: t.values[1])
    sc = ax.scatter(
        [t.values[1] for t in fr],
        [t.values[0] for t in fr],
        c=[float(t.attrs.get("grid_worst_radius", math.nan)) for t in fr],
        cmap="viridis",
        s=40,
        edgecolors="k",
        label="Pareto front",
        zorder=3,
    )
    ax.plot([t.values[1] for t in fr], [t.values[0] for t in fr], "k-", lw=0.8, zorder=2)
    fig.colorbar(sc, ax=ax, label="worst spectral radius on the tuning grid")
    if summary.default is not None:
        d = summary.default
        ax.scatter([d.values[1]], [d.values[0]], marker="s", s=80, facecolors="none", edgecolors="r", label="default")
    c = summary.chosen
    ax.scatter([c.values[1]], [c.values[0]], marker="*", s=160, c="r", label="chosen", zorder=4)
    ax.set_xlabel("torque chatter from IMU noise (steady-state RMS), N·m")
    ax.set_ylabel("worst settling time over the scenarios, s")
    beyond = f"; {outside} beyond the axes (on the edge, ▵)" if outside else ""
    ax.set_title(f"cwstab tune: {len(summary.trials)} trials, {len(summary.front)} on the front{beyond}", fontsize=10)
    ax.set_xlim(0.0, xmax)
    ax.set_ylim(0.0, ymax)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def _fmt(v: float, d: int = 3) -> str:
    return "—" if isinstance(v, float) and math.isnan(v) else f"{v:.{d}g}"


def tune_markdown(summary: TuneSummary, settings: Settings, header: Sequence[str]) -> str:
    """tune.md: the study, the grid, the front, the chosen design against the default and the limit."""
    s = summary
    tn = settings.tune
    out = ["# Tuning", "", *header, ""]
    out += [
        (
            f"- Objectives: worst settling time over {', '.join(s.limits)} (unconstrained MPC, nominal plant, "
            f"IMU noise {settings.noise.imu_sigma_deg:g}°, seed {settings.noise.seed}); steady-state torque RMS "
            "from the IMU noise (chatter)."
        ),
        (
            f"- Constraints: every plant of the tuning grid stable — {s.grid.describe()}; at most "
            f"{100 * tn.max_not_settled:g} % of a {tn.ensemble_samples}-sample ensemble (uniform over that box, "
            f"one noise seed each, `{tn.ensemble_scenario}`, batched engine) not settling."
        ),
        (
            f"- Sampler {tn.sampler}, seed {tn.seed}; {len(s.trials)} finished trials, "
            f"{sum(t.feasible for t in s.trials)} feasible, {len(s.front)} on the Pareto front."
        ),
        "",
        "## Chosen design against the default",
        "",
        "| | default | chosen |",
        "|---|---|---|",
    ]
    d, c = s.default, s.chosen

    def cell(t: TrialRecord | None, f: Any) -> str:
        return "—" if t is None else f(t)

    rows: list[tuple[str, Any]] = [
        ("trial", lambda t: str(t.number)),
        ("worst settling time, s", lambda t: _fmt(t.values[0])),
        ("chatter (torque RMS), N·m", lambda t: _fmt(t.values[1])),
        ("settle / limit (worst scenario)", lambda t: _fmt(ratios(t.attrs, s.limits)[0]) + "×"),
        ("peak / limit (worst scenario)", lambda t: _fmt(ratios(t.attrs, s.limits)[1]) + "×"),
        (
            "tuning grid: worst radius, unstable",
            lambda t: f"{t.attrs['grid_worst_radius']:.4f}, {t.attrs['grid_unstable']}",
        ),
        ("ensemble not settled (trial)", lambda t: f"{100 * t.attrs['not_settled_frac']:.2f} %"),
    ]
    for name, f in rows:
        out.append(f"| {name} | {cell(d, f)} | {cell(c, f)} |")
    st = s.stress_unstable
    out.append(
        "| ±30 % review grid (stress test): unstable | "
        + " | ".join(f"{st[k][0]} of {st[k][1]}" if k in st else "—" for k in ("default", "chosen"))
        + " |"
    )
    ec = s.ensemble_check
    out.append(
        "| ensemble re-check: not settled | "
        + " | ".join(f"{100 * ec[k]:.2f} %" if k in ec else "—" for k in ("default", "chosen"))
        + " |"
    )
    for name in s.limits:
        lim = s.limits[name]
        out.append(
            f"| {name}: settle s (limit {_fmt(lim.settling_time_s)}) | "
            + " | ".join(
                "—" if t is None else _fmt(float(t.attrs.get("settle_s", {}).get(name, math.nan))) for t in (d, c)
            )
            + " |"
        )
    out += ["", "Chosen parameters: " + ", ".join(f"{k} = {v}" for k, v in c.params.items()) + ".", ""]
    out += [
        "## Pareto front",
        "",
        "| trial | worst settle s | chatter N·m | grid radius | not settled | settle/limit |",
    ]
    out.append("|---|---|---|---|---|---|")
    for t in s.front:
        r = row(t, s.limits)
        out.append(
            f"| {t.number}{' (default)' if t.is_default else ''} | {_fmt(t.values[0])} | {_fmt(t.values[1])} | "
            f"{r['grid_worst_radius']:.4f} | {100 * r['not_settled_frac']:.2f} % | {_fmt(r['settle_ratio'])}× |"
        )
    out += ["", f"![Pareto front]({FIGURE_FILE})", ""]
    return "\n".join(out)


def write_tune_dir(summary: TuneSummary, settings: Settings, out: Path | str, header: Sequence[str]) -> list[Path]:
    """Write every tuning output into ``out`` (staged: all or nothing)."""
    out = Path(out)
    names = [PARETO_FILE, TRIALS_FILE, CHOSEN_FILE, FIGURE_FILE, TUNE_MD]
    with staged_dir(out, "tune") as stage:
        (stage / PARETO_FILE).write_text(rows_csv([row(t, summary.limits) for t in summary.front]), encoding="utf-8")
        (stage / TRIALS_FILE).write_text(rows_csv([row(t, summary.limits) for t in summary.trials]), encoding="utf-8")
        (stage / CHOSEN_FILE).write_text(chosen_toml(summary.chosen_settings, header), encoding="utf-8")
        pareto_figure(summary).savefig(stage / FIGURE_FILE, dpi=120)
        (stage / TUNE_MD).write_text(tune_markdown(summary, settings, header), encoding="utf-8")
    return [out / n for n in names]


def scenario_names(settings: Settings, model: RollModel | None = None) -> list[str]:
    """The objective's scenarios (validated; the plant's defaults for ``model`` when ``[tune] scenarios`` is empty)."""
    return [sc.name for sc in select_scenarios(settings, list(settings.tune.scenarios) or None, model=model)]
