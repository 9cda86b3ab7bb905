"""Write a sweep's output set: the files of :mod:`cwstab.artifacts.sweep`, the figures and ``sweep.md``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cwstab.artifacts.sweep import write_sweep_files
from cwstab.fileio import staged_dir
from cwstab.plotting import save_figure
from cwstab.sweep.figures import cdf_figure, params_figure, worst_figure
from cwstab.sweep.page import meta_dict, sweep_markdown
from cwstab.sweep.results import worst_rows


def write_sweep_outputs(result: Any, out_dir: Path | str) -> list[Path]:
    """Write the sweep directory (see :mod:`cwstab.artifacts.sweep`); staged, nothing half-written."""
    out = Path(out_dir)
    table = result.table
    meta = meta_dict(result)
    worst = worst_rows(table)
    with staged_dir(out, "sweep") as stage:
        write_sweep_files(stage, table, result.summary, meta, worst)
        figs: list[str] = []
        for sc in meta["scenarios"]:
            g = table[table["scenario"] == sc]
            for name, fig in (
                (f"cdf_settle_{sc}.png", cdf_figure(g, sc)),
                (f"settle_vs_params_{sc}.png", params_figure(g, sc, meta["spread"])),
                (f"worst_{sc}.png", worst_figure(result, worst[worst["scenario"] == sc], sc)),
            ):
                if fig is not None:
                    save_figure(fig, stage / name)
                    figs.append(name)
        (stage / "sweep.md").write_text(sweep_markdown(meta, result.summary, worst, figs), encoding="utf-8")
        names = [p.relative_to(stage).as_posix() for p in sorted(stage.rglob("*")) if p.is_file()]
    return [out / n for n in names]
