"""The files of a comparison: metrics.csv, trajectories.csv, torque_study.csv, one PNG per scenario, compare.md."""

from __future__ import annotations

from pathlib import Path

from cwstab.artifacts import limit_csv, metrics_csv, torque_study_csv, trajectories_csv
from cwstab.compare.page import compare_markdown, figure_name
from cwstab.compare.run import CompareResult
from cwstab.fileio import staged_dir
from cwstab.plotting import compare_figure, save_figure


def write_compare_outputs(result: CompareResult, out_dir: Path | str) -> list[Path]:
    """Write metrics.csv, trajectories.csv, one PNG per scenario and compare.md into ``out_dir``.

    All files are staged and moved in only when every one is complete (nothing half-written).
    Returns the final paths.
    """
    out = Path(out_dir)
    names = [metrics_csv.FILE_NAME, trajectories_csv.FILE_NAME]
    with staged_dir(out, "compare") as stage:
        metrics_csv.write_metrics(stage / metrics_csv.FILE_NAME, result.rows())
        trajectories_csv.write_trajectories(stage / trajectories_csv.FILE_NAME, result.runs)
        for sc in result.scenarios:
            runs = {c: result.runs[(sc.name, c)] for c in result.controllers}
            fig = compare_figure(runs, title=f"{sc.name}: {sc.description}")
            save_figure(fig, stage / figure_name(sc.name))
            names.append(figure_name(sc.name))
        if result.study is not None:
            torque_study_csv.write_study(stage / torque_study_csv.FILE_NAME, result.study)
            names.append(torque_study_csv.FILE_NAME)
        if result.limits:  # compare --limit: the limit next to metrics.csv
            (stage / limit_csv.LIMIT_FILE).write_text(limit_csv.limit_csv(result.limits), encoding="utf-8")
            traj = limit_csv.limit_trajectories_csv(result.limits)
            (stage / limit_csv.LIMIT_TRAJ_FILE).write_text(traj, encoding="utf-8")
            names += [limit_csv.LIMIT_FILE, limit_csv.LIMIT_TRAJ_FILE]
        (stage / "compare.md").write_text(compare_markdown(result), encoding="utf-8")
        names.append("compare.md")
    return [out / n for n in names]
