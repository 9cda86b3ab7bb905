"""``cwstab convert``: a PX4 ULog flight log to cwstab's CSV (roll, torque, armed), with what the log holds."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.identify import ROLL_DEFAULT, FromOpt, RollSigOpt, ToOpt, TorqueScaleOpt, TorqueSigOpt
from cwstab.cli.options import examples

NORM_COLUMN = "motor_command_norm"
"""The torque column of a CSV converted without ``--torque-scale``: the normalised command, not N·m."""
InArg = Annotated[Path, typer.Argument(help="PX4 ULog (.ulg).")]
OutOpt = Annotated[
    Path,
    typer.Option(
        "--out",
        help="CSV to write (time_s, roll_rad, motor_torque_Nm, armed; without --torque-scale the torque column is "
        "motor_command_norm, the normalised command).",
    ),
]


def csv_text(path: Path, **kw: object) -> tuple[str, int, float, tuple[str, ...]]:
    """The CSV text of a ULog's selected signals, its row count, sample time (s) and the loader's notes."""
    from cwstab.ulog import load_ulog

    lg = load_ulog(path, require_armed=False, **kw)  # type: ignore[arg-type]
    armed = lg.armed if lg.armed is not None else [True] * lg.n
    # without --torque-scale the command is not N·m: its column says so (identify: --columns motor=NORM_COLUMN)
    motor = "motor_torque_Nm" if "torque_scale_Nm" in lg.source else NORM_COLUMN
    lines = [f"time_s,roll_rad,{motor},armed"]
    lines += [f"{t:.9g},{r:.9g},{m:.9g},{int(a)}" for t, r, m, a in zip(lg.t, lg.theta, lg.tau_m, armed, strict=True)]
    return "\n".join(lines) + "\n", lg.n, lg.Ts, lg.notes


EPILOG = examples(
    "cwstab convert flight.ulg --out flight.csv",
    "cwstab convert flight.ulg --out span.csv --from 120 --to 300",
    "cwstab convert flight.ulg --out flight.csv --torque actuator_controls_0.control[0] --torque-scale 800",
)


def register(app: typer.Typer) -> None:
    """Register the command on ``app``."""

    @app.command("convert", epilog=EPILOG)
    def convert_cmd(
        ulg: InArg,
        out: OutOpt,
        roll: RollSigOpt = ROLL_DEFAULT,
        torque: TorqueSigOpt = None,
        torque_scale: TorqueScaleOpt = None,
        t_from: FromOpt = None,
        t_to: ToOpt = None,
    ) -> None:
        """Convert a PX4 ULog to a CSV log that `cwstab identify` reads (topics aligned on the torque clock)."""
        from rich.console import Console

        from cwstab.errors import LogError
        from cwstab.fileio import atomic_write_text, check_output_path
        from cwstab.ulog import summarize, summary_lines

        if out.is_dir():
            raise LogError(f"--out {out}: is a directory (expected a CSV path)")
        check_output_path("--out", out, [ulg], directory=False, error=LogError)
        text, n, Ts, notes = csv_text(
            ulg, roll=roll, torque=torque, torque_scale=torque_scale, t_from=t_from, t_to=t_to
        )
        atomic_write_text(out, text)
        console = Console()
        for line in summary_lines(summarize(ulg), topics=("vehicle_attitude", "actuator_controls_0")):
            console.print(line, markup=False, highlight=False)
        for note in notes:  # the span chosen and why; normalised units without --torque-scale
            console.print(note, markup=False, highlight=False, soft_wrap=True)
        if text.startswith(f"time_s,roll_rad,{NORM_COLUMN},"):
            why = f"column {NORM_COLUMN}: the normalised command, not N·m; identify reads it with --columns "
            why += f"motor={NORM_COLUMN} (J, K, B then per unit of command)"
            console.print(why, markup=False, highlight=False, soft_wrap=True)
        console.print(f"wrote {out}: {n} rows at {1.0 / Ts:.4g} Hz", markup=False, highlight=False)
