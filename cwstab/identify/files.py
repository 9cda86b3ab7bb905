"""Identification from files: load the logs (CSV or PX4 ULog), identify, write model.toml and the report."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from cwstab.config.sensors import SensorSettings
from cwstab.errors import IdentificationError
from cwstab.fileio import check_output_path
from cwstab.identify.core import identify
from cwstab.identify.result import IdentResult, IdentSettings
from cwstab.logs import LogWarning, RollLog, check_sensor_columns, crop_log, load_log
from cwstab.ulog import UlogOptions, is_ulog, load_ulog


def check_outputs(inputs: Sequence[Path | str], out: Path | str | None, report: Path | str | None) -> None:
    """Refuse an ``--out`` that is a directory or the same file as an input, and a ``--report`` that is a file."""
    if out is not None:
        o = Path(out)
        if o.is_dir():
            raise IdentificationError(f"--out {o}: is a directory (expected the path of model.toml)")
        check_output_path("--out", o, inputs, directory=False, error=IdentificationError)
    if report is not None:
        if Path(report).exists() and not Path(report).is_dir():
            raise IdentificationError(f"--report {report}: exists and is not a directory")
        check_output_path("--report", Path(report), inputs, directory=True, error=IdentificationError)


def identify_logs(
    paths: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    report: Path | str | None = None,
    ulog: UlogOptions | None = None,
    sensors: SensorSettings | None = None,
) -> IdentResult:
    """Load the logs, identify, and write the report; the result even when it is not usable.

    With ``sensors`` (``[sensors]``), a log without a configured channel is a one-line LogError
    (:func:`cwstab.logs.check_sensor_columns`), before anything is fitted or written.

    The loader's repair notes (``--resample``) are added to the result's notes. ``.ulg`` files are read
    as PX4 flight logs with ``ulog`` (signals, scale and span; see :mod:`cwstab.ulog`). The model.toml is
    written by the identify step (:func:`cwstab.steps.identify.identify_step`), then :func:`check_usable`.
    """
    from cwstab.identify.report import write_report

    s = settings or IdentSettings()
    load_notes: list[str] = []

    def load(p: Path | str) -> RollLog:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            if is_ulog(p):
                o = ulog or UlogOptions()
                lg = load_ulog(
                    p, roll=o.roll, torque=o.torque, torque_scale=o.torque_scale, t_from=o.t_from, t_to=o.t_to
                )
            else:
                o = ulog or UlogOptions()
                lg = crop_log(load_log(p, columns, arm_m=s.arm_m, resample=resample), o.t_from, o.t_to)
        if sensors is not None:
            check_sensor_columns(lg, sensors)
        load_notes.extend(lg.notes)
        return lg

    # numerical warnings (overflow in a wild start point, ...) are collected, never printed before an error line
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        logs = [load(p) for p in paths]
        val = [load(p) for p in validate]
        res = identify(logs, s, val)
    numeric = sorted({f"numerical warning during the fit: {w.message}" for w in caught})
    res = dataclasses.replace(res, notes=(*load_notes, *res.notes, *numeric))
    if report is not None:
        write_report(res, report)
    return res


def check_usable(res: IdentResult, first_log: Path | str, out: Path | str | None = None) -> IdentResult:
    """``res`` when J, K and B were identified, else an :class:`IdentificationError` naming ``first_log``.

    ``out``: where the model.toml was written anyway (for the record), said in the message.
    """
    if not res.usable:
        bad = next(k for k in ("J", "K", "B") if res.identifiability[k].startswith("not identified"))
        where = f" (written to {out} for the record; design refuses it)" if out is not None else ""
        raise IdentificationError(f"{first_log}: {bad} {res.identifiability[bad]}{where}")
    return res


def identify_files(
    paths: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    report: Path | str | None = None,
    ulog: UlogOptions | None = None,
) -> IdentResult:
    """Load the logs, identify, and write the report (:func:`identify_logs`); an error when not usable.

    No model.toml: that is the identify step's (:func:`cwstab.steps.identify.identify_step`, ``--out``).
    """
    check_outputs([*paths, *validate], None, report)
    res = identify_logs(
        paths, settings, validate=validate, columns=columns, resample=resample, report=report, ulog=ulog
    )
    return check_usable(res, paths[0])
