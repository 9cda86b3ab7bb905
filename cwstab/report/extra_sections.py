"""Report sections of the limit and of a tuning run, built from their files (no recomputation).

* :func:`limit_section` — from a compare directory holding ``limit.csv`` (and ``limit_trajectories.csv``):
  each controller's settle and peak as a ratio to the limit, and one figure per step scenario with the
  controllers' wingtip displacement beside the limit's least-settling trajectory.
* :func:`tuning_section` — from a ``cwstab tune`` directory: the Pareto front (pareto.csv), the chosen
  design (chosen.toml) and the Pareto figure.

Both return an :class:`ExtraSection` that the Markdown and PDF renderers lay out like any other section.
"""

from __future__ import annotations

import csv
import io
import math
import shutil
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.limit_csv import LIMIT_FILE, LIMIT_TRAJ_FILE, read_limit_csv, read_limit_trajectories
from cwstab.artifacts.tune import CHOSEN_FILE, PARETO_FILE, read_pareto_csv
from cwstab.errors import ReportError
from cwstab.limit import limit_ratios

FIG_DIR = "figures"


@dataclass(frozen=True)
class ExtraSection:
    """A report section: paragraphs, one table, figures (paths relative to the report directory)."""

    key: str
    title: str
    paragraphs: tuple[str, ...]
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    figures: tuple[tuple[str, str], ...]


def _read_csv(path: Path) -> list[dict[str, str]]:
    try:
        return list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read ({exc})") from None


def _x(v: float) -> str:
    if math.isnan(v):
        return "—"
    return "did not settle" if math.isinf(v) else f"{v:.2f}×"


def limit_section(compare_dir: Path, stage: Path) -> ExtraSection | None:
    """The limit section when ``compare_dir`` holds limit.csv, else None; figures are written under ``stage``."""
    path = compare_dir / LIMIT_FILE
    if not path.exists():
        return None
    limits = read_limit_csv(path)
    metrics = _read_csv(compare_dir / "metrics.csv")
    rows_in: list[dict[str, str | float | int]] = []
    for m in metrics:
        try:
            rows_in.append(
                {
                    "scenario": m["scenario"],
                    "controller": m["controller"],
                    "settling_time_s": float(m["settling_time_s"]),
                    "peak_tip_m": float(m["peak_tip_m"]),
                }
            )
        except (KeyError, ValueError):
            raise ReportError(f"{compare_dir / 'metrics.csv'}: expected settling_time_s and peak_tip_m") from None
    ratios = limit_ratios(rows_in, limits)
    oracle = {str(r["scenario"]): r for r in limits if float(r["reaction_s"]) == 0.0}
    rows = []
    for rec in rows_in:
        key = (str(rec["scenario"]), str(rec["controller"]))
        if key not in ratios:
            continue
        lim = oracle.get(key[0])
        lim_txt = "" if lim is None else f"{float(lim['settling_time_s']):.3g} s, {float(lim['peak_tip_m']):.3g} m"
        rs, rp = ratios[key]
        rows.append((key[0], f"`{key[1]}`", lim_txt, _x(rs), _x(rp)))
    figures = _limit_figures(compare_dir, stage, oracle)
    paragraphs = (
        (
            "The physical limit (`cwstab limit`, docs/limit.md): an oracle that knows each disturbance from the "
            "moment it starts, whose torque is piecewise constant at Ts, within ±τmax, and still waits out the delay. "
            "Each controller's settling time and peak as a ratio to it (1× = the limit; for a gust the oracle also "
            "knows the gust's future, so there is no meaningful ratio)."
        ),
    )
    return ExtraSection(
        key="limit",
        title="Distance to the physical limit",
        paragraphs=paragraphs,
        headers=("scenario", "controller", "limit (settle, peak)", "settle / limit", "peak / limit"),
        rows=tuple(rows),
        figures=figures,
    )


def _limit_figures(
    compare_dir: Path, stage: Path, oracle: dict[str, dict[str, str | float]]
) -> tuple[tuple[str, str], ...]:
    traj_path = compare_dir / LIMIT_TRAJ_FILE
    if not traj_path.exists() or not (compare_dir / "trajectories.csv").exists():
        return ()
    lim = read_limit_trajectories(traj_path)
    runs: dict[tuple[str, str], tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
    for r in _read_csv(compare_dir / "trajectories.csv"):
        t, tip = runs[(r["scenario"], r["controller"])]
        t.append(float(r["time_s"]))
        tip.append(float(r["tip_m"]))
    from matplotlib.figure import Figure

    out = []
    (stage / FIG_DIR).mkdir(parents=True, exist_ok=True)
    for sc in oracle:
        key = (sc, 0.0)
        if key not in lim or not sc.startswith("step"):
            continue
        fig = Figure(figsize=(7.0, 3.4))
        ax = fig.add_subplot(1, 1, 1)
        t_lim = lim[key]["time_s"]
        for (s, c), (t, tip) in sorted(runs.items()):
            if s == sc:
                ax.plot(t, tip, lw=1.0, label=c)
        ax.plot(t_lim, lim[key]["tip_settle_m"], "k--", lw=1.4, label="limit (least settling)")
        ax.set_xlim(max(0.0, t_lim[0] - 2.0), t_lim[0] + 15.0)
        ax.set_xlabel("time, s")
        ax.set_ylabel("wingtip displacement, m")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        name = f"{FIG_DIR}/limit_{sc}.png"
        fig.savefig(stage / name, dpi=110)
        out.append((name, f"{sc}: the controllers' wingtip displacement beside the limit's least-settling trajectory"))
    return tuple(out)


def tuning_section(tune_dir: Path, stage: Path) -> ExtraSection:
    """The tuning section from a ``cwstab tune`` directory (pareto.csv, chosen.toml, pareto.png)."""
    path = tune_dir / PARETO_FILE
    if not path.exists():
        raise ReportError(f"{tune_dir}: no {PARETO_FILE} (not a cwstab tune directory)")
    front = read_pareto_csv(path)
    rows = []
    for r in front:
        n = int(float(r["trial"]))
        mark = " (default)" if float(r["is_default"]) == 1.0 else ""
        rows.append(
            (
                f"{n}{mark}",
                f"{float(r['worst_settle_s']):.3g}",
                f"{float(r['chatter_Nm']):.3g}",
                f"{float(r['grid_worst_radius']):.4f}",
                f"{100 * float(r['not_settled_frac']):.2f} %",
                _x(float(r["settle_ratio"])),
            )
        )
    chosen = (tune_dir / CHOSEN_FILE).read_text(encoding="utf-8") if (tune_dir / CHOSEN_FILE).exists() else ""
    mpc = [
        ln
        for ln in chosen.splitlines()
        if ln.split("=")[0].strip() in ("Np", "q_theta", "r_torque", "poles", "terminal_weight", "wind_filter_tau_s")
    ]
    paragraphs = [
        (
            f"`cwstab tune` (docs/tune.md): {len(front)} non-dominated feasible designs (worst settling time over the "
            "scenarios against the torque chatter from IMU noise; every plant of the tuning grid stable and the "
            "ensemble's not-settled fraction within its bound)."
        ),
    ]
    if mpc:
        paragraphs.append("Chosen design (chosen.toml): " + "; ".join(ln.strip() for ln in mpc) + ".")
    figures: tuple[tuple[str, str], ...] = ()
    if (tune_dir / "pareto.png").exists():
        (stage / FIG_DIR).mkdir(parents=True, exist_ok=True)
        name = f"{FIG_DIR}/tune_pareto.png"
        shutil.copyfile(tune_dir / "pareto.png", stage / name)
        figures = ((name, "Pareto front: settle time against torque chatter, colour = worst grid radius"),)
    return ExtraSection(
        key="tuning",
        title="Tuning",
        paragraphs=tuple(paragraphs),
        headers=("trial", "worst settle (s)", "chatter (N·m)", "grid radius", "not settled", "settle / limit"),
        rows=tuple(rows),
        figures=figures,
    )


def section_markdown(sec: ExtraSection) -> list[str]:
    """Markdown lines of a section (heading level 2)."""
    out = [f"## {sec.title}", "", *(p + "\n" for p in sec.paragraphs)]
    if sec.rows:
        out += ["| " + " | ".join(sec.headers) + " |", "|" + "---|" * len(sec.headers)]
        out += ["| " + " | ".join(r) + " |" for r in sec.rows]
        out.append("")
    for file, caption in sec.figures:
        out += [f"![{caption}]({file})", "", f"*{caption}*", ""]
    return out


def extra_sections(compare_dir: Path, tune_dir: Path | None, stage: Path) -> tuple[ExtraSection, ...]:
    """The limit section (when the compare directory has limit.csv) and the tuning section (when given)."""
    out = [limit_section(compare_dir, stage)]
    if tune_dir is not None:
        out.append(tuning_section(tune_dir, stage))
    return tuple(s for s in out if s is not None)


def sections_markdown(sections: tuple[ExtraSection, ...]) -> str:
    """The sections as Markdown to append to report.md ("" when there are none)."""
    lines: list[str] = []
    for sec in sections:
        lines += ["", *section_markdown(sec)]
    return "\n".join(lines) + ("\n" if lines else "")
