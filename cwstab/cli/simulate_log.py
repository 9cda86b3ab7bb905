"""``cwstab simulate-log``: write a realistic test log from a chosen model (rehearse a test plan)."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import deprecated, examples, model_option

KINDS = ("weight", "steps", "prbs", "mixed")
"""The test kinds of :data:`cwstab.simlog.KINDS` (a test checks they match; no scipy for --help)."""

OutArg = Annotated[Path, typer.Argument(help="CSV log to write.")]
KindOpt = Annotated[str, typer.Option("--kind", help=f"Test kind: {', '.join(KINDS)}.")]
ModelOpt = Annotated[Path | None, model_option("to simulate")]
SigmaOpt = Annotated[
    float,
    typer.Option(
        "--imu-sigma-deg",
        help="IMU white noise σ on the roll angle, deg (the config's noise.imu_sigma_deg has the same default).",
    ),
]
OldSigmaOpt = Annotated[
    float | None,
    typer.Option("--noise-deg", help="Deprecated spelling of --imu-sigma-deg.", hidden=True, show_default=False),
]
EPILOG = examples(
    "cwstab simulate-log weights.csv",
    "cwstab simulate-log motor.csv --kind prbs --duration 300 --imu-sigma-deg 0.05",
    "cwstab simulate-log rig.csv --model model.toml --Td 0.8 --rate 100 --seed 3",
)


def register(app: typer.Typer) -> None:
    """Register the command on ``app``."""

    @app.command("simulate-log", epilog=EPILOG)
    def simulate_log_cmd(
        out: OutArg,
        kind: KindOpt = "weight",
        duration: Annotated[float, typer.Option("--duration", help="Log length, s.")] = 120.0,
        rate: Annotated[float, typer.Option("--rate", help="Sample rate, Hz (10–2000).")] = 50.0,
        imu_sigma_deg: SigmaOpt = 0.1,
        noise_deg: OldSigmaOpt = None,
        bias_deg: Annotated[float, typer.Option("--bias-deg", help="IMU bias, deg.")] = 0.0,
        quant_deg: Annotated[float, typer.Option("--quant-deg", help="IMU quantisation step, deg.")] = 0.0,
        quant_mrad: Annotated[float, typer.Option("--quant-mrad", help="Encoder/IMU quantisation step, mrad.")] = 0.0,
        start_at_step: Annotated[
            bool, typer.Option("--start-at-step", help="First step at t = 0 (rig at rest before; no rest recorded).")
        ] = False,
        saturation_deg: Annotated[float, typer.Option("--saturation-deg", help="IMU range ±deg (0 = none).")] = 0.0,
        weight_lb: Annotated[float, typer.Option("--weight-lb", help="Wingtip weight, lb.")] = 15.0,
        motor_nm: Annotated[float, typer.Option("--motor-nm", help="Motor step/PRBS amplitude, N·m.")] = 400.0,
        hold_min: Annotated[float, typer.Option("--hold-min", help="Shortest hold of weights/steps, s.")] = 8.0,
        hold_max: Annotated[float, typer.Option("--hold-max", help="Longest hold of weights/steps, s.")] = 15.0,
        prbs_bit: Annotated[float, typer.Option("--prbs-bit", help="PRBS bit time, s.")] = 1.0,
        seed: Annotated[int, typer.Option("--seed", help="Seed of inputs and noise.")] = 0,
        model: ModelOpt = None,
        J: Annotated[float | None, typer.Option("--J", help="Override J, kg·m² (default: the model's).")] = None,
        K: Annotated[float | None, typer.Option("--K", help="Override K, N·m/rad (default: the model's).")] = None,
        B: Annotated[float | None, typer.Option("--B", help="Override B, N·m·s/rad (default: the model's).")] = None,
        Td: Annotated[float | None, typer.Option("--Td", help="Override Td, s (default: the model's).")] = None,
        Tm: Annotated[
            float | None, typer.Option("--Tm", help="First-order motor lag time constant, s (default: the model's).")
        ] = None,
        roll_unit: Annotated[str, typer.Option("--roll-unit", help="Roll column unit: deg or rad.")] = "deg",
        weight_column: Annotated[
            bool, typer.Option("--weight-column", help="Write weights as a weight_lb column instead of torque.")
        ] = False,
        config: Annotated[
            Path | None,
            typer.Option(
                "--config",
                help="Settings TOML: its [wing] span_m, and its [sensors] IMUs add one column per channel "
                "(imu0_roll_rad, imu0_rate_rad_s, imu1_...; default: built-in settings).",
                show_default=False,
            ),
        ] = None,
    ) -> None:
        """Simulate a roll test log (open loop, exact ZOH with the true fractional delay)."""
        from rich.console import Console

        from cwstab.artifacts.model_toml import read_model_toml
        from cwstab.config import load_settings
        from cwstab.fileio import check_output_path
        from cwstab.model import RollModel
        from cwstab.simlog import SimLogSettings, simulate_log, write_log

        if noise_deg is not None:
            deprecated("--noise-deg", "--imu-sigma-deg")
            imu_sigma_deg = noise_deg
        check_output_path("OUT", out, [model, config], directory=False)
        settings = load_settings(config)
        arm = settings.wing.arm_m
        base = read_model_toml(model) if model is not None else RollModel.nominal()
        m = RollModel(
            J if J is not None else base.J,
            K if K is not None else base.K,
            B if B is not None else base.B,
            Td if Td is not None else base.delay,
            Tm if Tm is not None else base.Tm,
        )
        s = SimLogSettings(
            kind=kind,
            duration_s=duration,
            rate_hz=rate,
            noise_deg=imu_sigma_deg,
            bias_deg=bias_deg,
            quant_deg=quant_deg,
            quant_mrad=quant_mrad,
            start_at_step=start_at_step,
            saturation_deg=saturation_deg,
            weight_lb=weight_lb,
            motor_Nm=motor_nm,
            hold_s=(hold_min, hold_max),
            prbs_bit_s=prbs_bit,
            seed=seed,
        )
        log = simulate_log(
            m, s, arm_m=arm, name=str(out), sensors=settings.sensors, imu_sigma_deg=settings.noise.imu_sigma_deg
        )
        write_log(log, out, roll_unit=roll_unit, weight_arm_m=arm if weight_column else None)
        Console().print(
            f"wrote {out}: {kind}, {log.n} samples at {rate:g} Hz, J={m.J:g} K={m.K:g} B={m.B:g} Td={m.delay:g}"
            + (f" Tm={m.Tm:g}" if m.Tm > 0 else ""),
            markup=False,
            highlight=False,
        )
