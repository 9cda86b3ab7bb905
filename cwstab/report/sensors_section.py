"""The report's sensors section: the sensor set, the identified noise, the causal limit and the closed loop per set.

Built from files, never recomputed:

* the sensor set of the run: the settings' ``[sensors]`` and ``[observer] sensors``;
* the noise: model.toml's ``[noise]`` (``cwstab identify``), else "config value, not identified";
* the causal limit per sensor set: ``causal_sensor_sets.csv`` of ``cwstab limit --causal-chatter N --sensor-sets``
  in the compare directory or in its sibling ``limit/`` (else the section says how to make it: minutes per
  scenario, so ``make report`` does not);
* the closed loop per sensor set: ``sensor_metrics.csv`` of ``cwstab compare --sensors`` in the compare directory.

Shown when any of them says more than the paper's default: an identified ``[noise]``, a declared ``[sensors]`` or
``[observer] sensors = "all"``, or one of the two files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.csvio import csv_records, float_cell
from cwstab.artifacts.limit_csv import SENSOR_SETS_FILE
from cwstab.artifacts.metrics_csv import MetricsRecord
from cwstab.artifacts.model_toml import NoiseEntry, NoiseValue
from cwstab.compare.sensor_outputs import CON, SENSOR_FIGURE, SENSOR_METRICS_FILE, read_sensor_metrics
from cwstab.config import Settings
from cwstab.config.sensors import resolved_imus
from cwstab.report.extra_sections import ExtraSection

TITLE = "Sensors"
LIMIT_COMMAND = "cwstab limit --model MODEL.toml [--config C.toml] --causal-chatter 34 --sensor-sets --out OUT/limit"
COMPARE_COMMAND = "cwstab compare --model MODEL.toml [--config C.toml] --sensors standard --out OUT/compare"


@dataclass(frozen=True)
class SensorsSection:
    """The sensors section: its sub-sections (heading level 3) and the closed-loop figure, when there is one."""

    parts: tuple[ExtraSection, ...]
    figure: Path | None
    """``compare_sensors.png`` of the compare directory (copied into the report's figures)."""
    records: tuple[tuple[str, MetricsRecord], ...] = ()
    """The rows of ``sensor_metrics.csv`` (sensor set, record), for the claims table."""


def _deg(v: float, rate: bool = False) -> str:
    return f"{math.degrees(v):.3g} °/s" if rate else f"{math.degrees(v):.3g}°"


def _ci(v: NoiseValue, rate: bool = False) -> str:
    return f"[{_deg(v.low, rate)}, {_deg(v.high, rate)}]" if v.low != v.high else "—"


def sensor_set_text(settings: Settings) -> str:
    """The run's sensors in words (channels and rates; who reads them)."""
    Ts = settings.mpc.Ts
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    parts = [f"{m.prefix}: {' + '.join(m.channels)} at {m.rate_hz:g} Hz" for m in imus]
    who = (
        'the IMU estimator reads every channel (`[observer] sensors = "all"`)'
        if settings.observer.sensors == "all"
        else 'the observer reads the angle once per control period (`[observer] sensors = "angle"`)'
    )
    default = (
        " — the paper's configuration" if settings.sensors.is_default and settings.observer.sensors == "angle" else ""
    )
    return f"Sensor set of this run: {'; '.join(parts)}{default}; {who}."


def noise_part(noise: NoiseEntry | None, settings: Settings) -> ExtraSection:
    """The identified noise (model.toml ``[noise]``) next to the config's value."""
    cfg = f"{settings.noise.imu_sigma_deg:g}°"
    rows: list[tuple[str, str, str, str]] = []
    if noise is not None and noise.angle_sigma is not None:
        a = noise.angle_sigma
        white = "" if noise.angle_white else " (correlated over a few samples: the white σ understates)"
        rows.append(("angle σ per sample", _deg(a.value) + white, _ci(a), cfg))
    else:
        rows.append(("angle σ per sample", "config value, not identified", "—", cfg))
    if noise is not None:
        per = f" (per sample of {noise.rate_Ts:g} s)" if noise.rate_Ts else ""
        for label, v in (
            (f"gyro σ{per}", noise.rate_sigma),
            ("gyro bias", noise.bias),
            ("gyro bias instability", noise.bias_instability),
        ):
            if v is not None:
                rows.append((label, _deg(v.value, True), _ci(v, True), "—"))
    how = noise.method if noise is not None and noise.method else ""
    para = (
        "The sensor noise `cwstab identify` measured on the logs (model.toml `[noise]`, 95 % intervals"
        + (f"; the angle's σ: {how}" if how else "")
        + "), next to the config's `[noise] imu_sigma_deg`. The design takes the identified σ unless the user set "
        "one or the configured σ lies inside the identified interval (`cwstab design --noise`, docs/design.md)."
        if noise is not None
        else "model.toml has no `[noise]` section: the angle's σ is the config value, not identified."
    )
    heads = ("quantity", "identified", "95 % interval", "config")
    return ExtraSection("sensors-noise", "Identified noise", (sensor_set_text(settings), para), heads, tuple(rows), ())


def causal_file(compare_dir: Path) -> Path | None:
    """``causal_sensor_sets.csv`` in the compare directory or its sibling ``limit/``, or None."""
    for p in (compare_dir / SENSOR_SETS_FILE, compare_dir.parent / "limit" / SENSOR_SETS_FILE):
        if p.is_file():
            return p
    return None


def _s(v: float) -> str:
    return "not settled" if math.isinf(v) else ("—" if math.isnan(v) else f"{v:.2f}")


def limit_part(path: Path | None) -> ExtraSection:
    """The causal limit per sensor set (scenarios × sets, least settle in s), or how to compute it."""
    title = "The causal limit per sensor set"
    if path is None:
        para = (
            "Not computed for this report: the least settle any linear controller reaches through each sensor set "
            "(docs/limit.md) takes minutes per scenario, so `make report` does not run it. Make it with "
            f"`{LIMIT_COMMAND}` and re-run the report: it is read from there or from the compare directory."
        )
        return ExtraSection("sensors-limit", title, (para,), (), (), ())
    need = ("scenario", "sensor_set", "settling_time_s", "chatter_cap_Nm", "noise_margin")
    recs = csv_records(path, need, "causal limit per sensor set")
    sets = list(dict.fromkeys(str(r["sensor_set"]) for _, r in recs))
    scen = list(dict.fromkeys(str(r["scenario"]) for _, r in recs))
    cell = {
        (str(r["scenario"]), str(r["sensor_set"])): float_cell(path, i, "settling_time_s", str(r["settling_time_s"]))
        for i, r in recs
    }
    rows = tuple((sc, *(_s(cell.get((sc, s), math.nan)) for s in sets)) for sc in scen)
    cap = recs[0][1]["chatter_cap_Nm"] if recs else "?"
    margin = recs[0][1]["noise_margin"] if recs else "?"
    para = (
        f"Least settling time (s) of any linear time-invariant controller through each sensor set at the same "
        f"torque chatter cap of {cap} N·m, noise margin {margin} (`cwstab limit --sensor-sets`, docs/limit.md; "
        f"{path.name})."
    )
    return ExtraSection("sensors-limit", title, (para,), ("scenario", *sets), rows, ())


def closed_loop_part(records: Sequence[tuple[str, MetricsRecord]], source: Path | None) -> ExtraSection:
    """The constrained MPC per sensor set (settle and peak, and the settle against the first set), or how."""
    title = "The closed loop per sensor set"
    if source is None:
        para = (
            "No per-sensor-set comparison in the compare directory. Make one with "
            f"`{COMPARE_COMMAND}` (sets: docs/cli.md) and re-run the report."
        )
        return ExtraSection("sensors-closed-loop", title, (para,), (), (), ())
    con = [(n, r) for n, r in records if r.controller == CON]
    first: dict[str, float] = {}
    for _, r in con:
        first.setdefault(r.scenario, r.settling_time_s)
    rows = []
    for n, r in sorted(con, key=lambda nr: list(first).index(nr[1].scenario)):
        base = first[r.scenario]
        rel = (
            f"{100 * (r.settling_time_s / base - 1):+.0f} %"
            if math.isfinite(base + r.settling_time_s) and base > 0
            else "—"
        )
        rows.append((r.scenario, f"`{n}`", _s(r.settling_time_s), f"{100 * r.peak_tip_m:.1f}", rel))
    sets = list(dict.fromkeys(n for n, _ in records))
    para = (
        f"The constrained MPC through each sensor set (`cwstab compare --sensors`, {SENSOR_METRICS_FILE}; sets "
        f"{', '.join(f'`{s}`' for s in sets)}; the settle against the first set `{sets[0] if sets else ''}`)."
    )
    heads = ("scenario", "sensor set", "settle (s)", "peak tip (cm)", "settle vs first")
    return ExtraSection("sensors-closed-loop", title, (para,), heads, tuple(rows), ())


def sensors_section(noise: NoiseEntry | None, settings: Settings, compare_dir: Path) -> SensorsSection | None:
    """The section, or None when nothing in it differs from the paper's default (see the module docstring)."""
    causal = causal_file(compare_dir)
    metrics = compare_dir / SENSOR_METRICS_FILE
    source = metrics if metrics.is_file() else None
    custom = not settings.sensors.is_default or settings.observer.sensors != "angle"
    if noise is None and causal is None and source is None and not custom:
        return None
    records = read_sensor_metrics(metrics) if source is not None else ()
    fig = compare_dir / SENSOR_FIGURE
    parts = (noise_part(noise, settings), limit_part(causal), closed_loop_part(records, source))
    return SensorsSection(parts, fig if source is not None and fig.is_file() else None, records)


def section_lines(sec: SensorsSection, figure_lines: Sequence[str]) -> list[str]:
    """Markdown lines of the section (``## Sensors``, its parts as ``###``), the figure's lines last."""
    out = [f"## {TITLE}", ""]
    for p in sec.parts:
        out += [f"### {p.title}", "", *(t + "\n" for t in p.paragraphs)]
        if p.rows:
            out += ["| " + " | ".join(p.headers) + " |", "|" + "---|" * len(p.headers)]
            out += ["| " + " | ".join(r) + " |" for r in p.rows]
            out.append("")
    return [*out, *figure_lines]
