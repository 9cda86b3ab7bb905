"""``cwstab identify``: fit J, K, B and the delay from test logs; write model.toml and a report."""

import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from cwstab.cli.options import ConfigOpt, examples

if TYPE_CHECKING:
    from rich.table import Table

    from cwstab.identify import IdentResult

ROLL_DEFAULT = "vehicle_attitude"
"""The ``--roll`` default: :data:`cwstab.ulog.ROLL_DEFAULT` (a test checks they match; no pyulog for --help)."""
EPILOG = examples(
    "cwstab identify weights.csv motor.csv --out model.toml",
    "cwstab identify weights.csv --validate held_out.csv --bootstrap 200 --report identify",
    "cwstab identify flight.ulg --from 120 --to 300 --method inverse-dynamics --out model.toml",
)

LogsArg = Annotated[
    list[Path], typer.Argument(help="Estimation logs: CSV (weight and/or motor tests) or PX4 ULog (.ulg).")
]
RollSigOpt = Annotated[str, typer.Option("--roll", help="ULog: roll topic with a quaternion (or TOPIC.FIELD in rad).")]
TorqueSigOpt = Annotated[
    str | None,
    typer.Option(
        "--torque",
        help="ULog: roll-torque TOPIC.FIELD (default vehicle_torque_setpoint.xyz[0], "
        "else actuator_controls_0.control[0]).",
    ),
]
SPAN_NOTE = re.compile(r": span \d+\.\d+–\d+\.\d+ s chosen ")
"""The note of :func:`cwstab.ulog.choose_span` (printed with the summary, not as a warning)."""
TorqueScaleOpt = Annotated[
    float | None,
    typer.Option(
        "--torque-scale",
        help="ULog: N·m of roll torque per unit of the normalised torque field (default: none, the model is then "
        "in normalised units and says so; how to choose it: docs/identify.md).",
        show_default=False,
    ),
]
FromOpt = Annotated[
    float | None,
    typer.Option(
        "--from",
        help="Start of the span, s from the log start, on CSV and ULog logs (default: the start of the log; a "
        "ULog: the longest armed span without a topic gap, stated).",
        show_default=False,
    ),
]
ToOpt = Annotated[
    float | None,
    typer.Option(
        "--to",
        help="End of the span, s from the log start, on CSV and ULog logs (default: the end of the log; a ULog: "
        "the longest armed span without a topic gap).",
        show_default=False,
    ),
]
OutOpt = Annotated[
    Path | None, typer.Option("--out", help="Write model.toml here (default: print only).", show_default=False)
]
ReportOpt = Annotated[
    Path | None,
    typer.Option(
        "--report", help="Write identify.md and plots into this directory (default: none).", show_default=False
    ),
]
ValidateOpt = Annotated[
    list[Path] | None,
    typer.Option("--validate", help="Held-out validation log (repeatable; default: none).", show_default=False),
]
ColumnsOpt = Annotated[
    str | None,
    typer.Option(
        "--columns",
        help="Column mapping, e.g. roll=IMU_roll,motor=cmd,time=t (keys: time, roll, "
        "roll_deg, motor, disturbance, weight_lb, weight_kg; default: the columns named as these keys).",
    ),
]
DelayOpt = Annotated[
    float | None,
    typer.Option(
        "--delay", help="Fix the input delay Td, s, instead of fitting it (default: fitted).", show_default=False
    ),
]
BootOpt = Annotated[int, typer.Option("--bootstrap", help="Residual-bootstrap replicates (0 = none).")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Bootstrap seed.")]
MethodOpt = Annotated[
    str, typer.Option("--method", help="output-error (default) or inverse-dynamics (integrating axes, closed loop).")
]
CoulombOpt = Annotated[
    bool, typer.Option("--coulomb", help="Inverse dynamics: add Coulomb friction and a constant torque offset.")
]
StiffOpt = Annotated[
    bool, typer.Option("--stiffness/--no-stiffness", help="Inverse dynamics: estimate K (or fix K = 0).")
]
CutoffOpt = Annotated[
    float | None,
    typer.Option(
        "--id-cutoff",
        help="Inverse-dynamics low-pass cut-off, Hz (default: the lesser of 0.1 × the sample rate and 20 Hz).",
        show_default=False,
    ),
]
MaxDelayOpt = Annotated[
    float | None, typer.Option("--max-delay", help="Largest delay searched, s (default: a third of the longest log).")
]
InitialOpt = Annotated[
    str,
    typer.Option(
        "--initial",
        help="Initial condition: rest (at rest, no torque before the log: a log that starts at a step), "
        "free (initial angle and rate fitted) or auto (rest when the first samples are flat within the noise).",
    ),
]
LagOpt = Annotated[str, typer.Option("--lag", help="Motor lag Tm: auto (fitted with Td, kept if identified) or off.")]
MaxLagOpt = Annotated[
    float | None, typer.Option("--max-lag", help="Largest motor lag searched, s (default: half of max(Td, 1/ωn)).")
]
UnitCheckOpt = Annotated[
    bool,
    typer.Option(
        "--unit-check/--no-unit-check", help="Refuse J, K, B all ~57.3x off the nominal wing (a deg/rad mix-up)."
    ),
]
OffsetOpt = Annotated[
    str,
    typer.Option(
        "--offset",
        help="Sensor offset: free (fitted), zero (the sensor reads 0 at rest; needs a start at rest) or auto "
        "(zero with --initial rest when the first samples read 0, else free).",
    ),
]
AllowShortOpt = Annotated[
    bool,
    typer.Option(
        "--allow-short",
        help="Accept a log shorter than two time constants of the slowest mode plus Td (a note instead of the "
        "'too short for the dynamics' error).",
    ),
]
CovarianceOpt = Annotated[
    str,
    typer.Option(
        "--covariance",
        help="Parameter covariance: auto (i.i.d. when the residuals are white, else widened for their "
        "correlation), iid, or newey-west.",
    ),
]
ResampleOpt = Annotated[
    bool, typer.Option("--resample", help="Resample irregular timestamps onto a uniform grid (with a warning).")
]


def summary_table(res: "IdentResult") -> "Table":
    """Parameters and fit per log as a rich table."""
    from rich.table import Table

    from cwstab.ulog import is_normalised, normalised_unit

    unit = normalised_unit if is_normalised(res.sources) else str  # no --torque-scale: per unit of command
    table = Table(title=f"cwstab identify ({res.method}, {res.elapsed_s:.2f} s)", header_style="bold")
    for h in ("parameter", "value", "std. error", "95 % interval", "unit"):
        table.add_column(h, justify="left" if h in ("parameter", "unit") else "right")
    for p in (*res.params, *res.extra):
        table.add_row(p.name, f"{p.value:.6g}", f"{p.stderr:.3g}", f"[{p.low:.6g}, {p.high:.6g}]", unit(p.unit))
    table.add_section()
    for f in res.fits:
        white = "white" if f.whiteness.passed else "NOT white"
        table.add_row(f.name, f"{f.fit_pct:.1f} %", f.role, f"{f.quantity}, {white}", "fit %")
    return table


def register(app: typer.Typer) -> None:
    """Register the command on ``app``."""

    @app.command("identify", epilog=EPILOG)
    def identify_cmd(
        logs: LogsArg,
        out: OutOpt = None,
        report: ReportOpt = None,
        validate: ValidateOpt = None,
        columns: ColumnsOpt = None,
        delay: DelayOpt = None,
        bootstrap: BootOpt = 0,
        seed: SeedOpt = 0,
        method: MethodOpt = "output-error",
        coulomb: CoulombOpt = False,
        stiffness: StiffOpt = True,
        id_cutoff: CutoffOpt = None,
        max_delay: MaxDelayOpt = None,
        resample: ResampleOpt = False,
        initial: InitialOpt = "auto",
        lag: LagOpt = "auto",
        max_lag: MaxLagOpt = None,
        unit_check: UnitCheckOpt = True,
        offset: OffsetOpt = "auto",
        allow_short: AllowShortOpt = False,
        covariance: CovarianceOpt = "auto",
        roll: RollSigOpt = ROLL_DEFAULT,
        torque: TorqueSigOpt = None,
        torque_scale: TorqueScaleOpt = None,
        t_from: FromOpt = None,
        t_to: ToOpt = None,
        config: ConfigOpt = None,
    ) -> None:
        """Fit J, K, B and the delay Td (where identifiable) to test logs, with uncertainty."""
        from rich.console import Console

        from cwstab.config import load_settings
        from cwstab.identify import IdentSettings
        from cwstab.logs import parse_columns
        from cwstab.steps.identify import identify_step
        from cwstab.ulog import UlogOptions, is_ulog, summarize, summary_lines

        config_settings = load_settings(config)
        arm = config_settings.wing.arm_m
        settings = IdentSettings(
            method=method,
            delay=delay,
            max_delay_s=max_delay,
            coulomb=coulomb,
            stiffness=stiffness,
            id_cutoff_hz=id_cutoff,
            bootstrap=bootstrap,
            seed=seed,
            arm_m=arm,
            initial=initial,
            lag=lag,
            max_lag_s=max_lag,
            unit_check=unit_check,
            offset=offset,
            allow_short=allow_short,
            covariance=covariance,
        )
        res = identify_step(
            logs,
            settings,
            validate=validate or [],
            columns=parse_columns(columns),
            resample=resample,
            out=out,
            report=report,
            ulog=UlogOptions(roll, torque, torque_scale, t_from, t_to),
            sensors=config_settings.sensors,
        )
        console = Console()
        err = Console(stderr=True)
        for note in res.notes:
            if SPAN_NOTE.search(note):  # a flight log's chosen span: part of the summary, not a warning
                console.print(note, markup=False, highlight=False, soft_wrap=True)
            else:
                err.print(f"cwstab: warning: {note}", markup=False, highlight=False)
        for path in (*logs, *(validate or [])):
            if is_ulog(path):  # what the flight log holds: rates, armed spans, dropouts
                for line in summary_lines(
                    summarize(path), topics=(roll, "actuator_controls_0", "vehicle_torque_setpoint")
                ):
                    console.print(line, markup=False, highlight=False)
        console.print(summary_table(res))
        from cwstab.identify.noise_logs import noise_summary

        for line in noise_summary(res.noise):
            console.print(line, markup=False, highlight=False, soft_wrap=True)
        for key, why in res.identifiability.items():
            if "--method" in why:
                err.print(f"cwstab: warning: {key}: {why}", markup=False, highlight=False, soft_wrap=True)
            elif not why.startswith(("identified", "rest", "free", "auto")):
                console.print(f"{key}: {why}", markup=False, highlight=False)
        if out is not None:
            console.print(f"wrote {out}", markup=False, highlight=False)
        if report is not None:
            console.print(f"wrote {report / 'identify.md'}", markup=False, highlight=False)
