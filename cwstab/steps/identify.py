"""The identify step: test logs → model.toml (+ the identify report directory).

:func:`identify_step` checks the outputs, runs :func:`cwstab.identify.files.identify_logs` (load, identify,
report) and writes ``model.toml`` with :func:`cwstab.artifacts.model_toml.write_model_toml` (also when the
model is not usable, for the record), then refuses an unusable model. ``cwstab identify`` calls it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from cwstab.artifacts.model_toml import write_model_toml
from cwstab.config.sensors import SensorSettings
from cwstab.identify.files import check_outputs, check_usable, identify_logs
from cwstab.identify.result import IdentResult, IdentSettings
from cwstab.ulog import UlogOptions


def identify_step(
    paths: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    out: Path | str | None = None,
    report: Path | str | None = None,
    ulog: UlogOptions | None = None,
    sensors: SensorSettings | None = None,
) -> IdentResult:
    """Identify from files and write ``out`` (model.toml) and ``report`` (only if the logs loaded and fitted).

    ``sensors`` (the config's ``[sensors]``): every log must hold each configured channel (LogError first).

    Raises
    ------
    IdentificationError
        Bad outputs (``out`` a directory or an input), bad logs, or J, K or B not identified (``out``
        written then, for the record).
    """
    check_outputs([*paths, *validate], out, report)
    res = identify_logs(
        paths,
        settings,
        validate=validate,
        columns=columns,
        resample=resample,
        report=report,
        ulog=ulog,
        sensors=sensors,
    )
    if out is not None:
        write_model_toml(res, out)
    return check_usable(res, paths[0], out)
