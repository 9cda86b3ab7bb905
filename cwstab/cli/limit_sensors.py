"""``cwstab limit --sensor-sets``: the sensor sets asked for and the command line that reproduces the table."""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - types only
    from cwstab.config import Settings
    from cwstab.limit.sensorsets import SensorSet
    from cwstab.simulate.scenarios import Scenario


def chosen_sets(
    settings: Settings, named: bool, specs: Sequence[str], imu_rate: float | None, two_imus: bool
) -> tuple[SensorSet, ...]:
    """The named comparison list (``named`` or ``--imu-rate``/``--two-imus`` given), the configured set when the
    config declares ``[sensors]`` (unless it is one of them), then each ``--sensor-set``."""
    from cwstab.limit.sensorsets import configured_set, named_sets, parse_set

    out: list[SensorSet] = []
    if named or imu_rate is not None or two_imus:
        out.extend(named_sets(settings, imu_rate, two_imus))
        if not settings.sensors.is_default:
            conf = configured_set(settings)
            if all(conf.channels != s.channels for s in out):
                out.append(conf)
    for spec in specs:
        s = parse_set(spec, settings)
        if all(s.name != o.name for o in out):
            out.append(s)
    return tuple(out)


def reproduce_command(
    model: Path | None,
    config: Path | None,
    delay: float | None,
    tau_max: float | None,
    scenarios: Sequence[Scenario],
    reactions: Sequence[float] | None,
    cap: float,
    margin: float,
    named: bool,
    specs: Sequence[str] | None,
    imu_rate: float | None,
    two_imus: bool,
    n_taps: int,
    n_fast: int,
    out: Path | None,
) -> str:
    """The ``cwstab limit`` command line of these options (for ``limit.md``)."""
    args = ["cwstab", "limit"]
    for flag, v in (("--model", model), ("--config", config), ("--delay", delay), ("--tau-max", tau_max)):
        if v is not None:
            args += [flag, str(v)]
    for sc in scenarios:
        args += ["--scenario", sc.name]
    for r in reactions or ():
        args += ["--reaction", f"{r:g}"]
    args += ["--causal-chatter", f"{cap:g}", "--noise-margin", f"{margin:g}"]
    if named:
        args.append("--sensor-sets")
    for s in specs or ():
        args += ["--sensor-set", s]
    if imu_rate is not None:
        args += ["--imu-rate", f"{imu_rate:g}"]
    if two_imus:
        args.append("--two-imus")
    args += ["--taps", str(n_taps), "--fast-taps", str(n_fast)]
    if out is not None:
        args += ["--out", str(out)]
    return " ".join(shlex.quote(a) for a in args)
