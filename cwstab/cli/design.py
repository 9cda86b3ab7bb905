"""``cwstab design``: design the estimation-based MPC, review it and export it for the microcontroller.

Writes ``design.json`` (every matrix with units, sources, content hash), ``design.md`` (the review),
``cwstab_gains.h`` and the C controller sources — all staged and moved into ``--out`` only when every
file is complete (:func:`cwstab.steps.design.design_step`).
"""

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, examples, model_option
from cwstab.registry import EXPORT_TARGETS, help_list

if TYPE_CHECKING:
    from cwstab.config import Settings
    from cwstab.steps.design import DesignRun

ModelArg = Annotated[
    Path | None,
    typer.Argument(
        help="Same as --model (kept for older scripts; default: the nominal wing).", show_default=False, metavar="MODEL"
    ),
]
ModelOpt = Annotated[Path | None, model_option("from `cwstab identify`: the model to design for")]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Directory for design.json, design.md, cwstab_gains.h and the C files "
        "(default: none; the review is printed and nothing is written).",
        show_default=False,
    ),
]
DoubleOpt = Annotated[bool, typer.Option("--double", help="Export double-precision arrays instead of float32.")]
TargetOpt = Annotated[
    str | None,
    typer.Option(
        "--target",
        help=f"Also cross-compile the exported controller ({help_list(EXPORT_TARGETS)}; needs --out; default: none).",
        show_default=False,
    ),
]

NoiseOpt = Annotated[
    str,
    typer.Option(
        "--noise",
        help="IMU σ of the design: auto (the σ identified in model.toml [noise], unless σ is set by the user or the "
        "configured σ lies inside the identified interval), identified, or config (docs/design.md).",
    ),
]
SigmaOpt = Annotated[
    float | None,
    typer.Option(
        "--imu-sigma-deg",
        help="IMU white noise σ on the roll angle, deg (sets noise.imu_sigma_deg; default: the config's, 0.1).",
        show_default=False,
    ),
]

EPILOG = examples(
    "cwstab design",
    "cwstab design --model model.toml --tau-max 600 --config wing.toml --out design",
    "cwstab design --model model.toml --noise identified --out design",
    "cwstab design --out design --target cortex-m4",
)


def run_design(
    model: Path | None, out: Path | None, config: Path | None, delay: float | None, tau_max: float | None, **kw: Any
) -> "DesignRun":
    """The design step with the CLI's defaults: without ``out`` it runs in a temporary directory (nothing kept)."""
    import tempfile

    from cwstab.cli.options import settings_with
    from cwstab.errors import ConfigError
    from cwstab.simulate.scenarios import all_scenarios
    from cwstab.steps.design import check_target, design_step
    from cwstab.steps.design_noise import config_sets_sigma

    check_target(kw.get("target"))
    if kw.get("target") is not None and out is None:
        raise ConfigError("--target: the cross build needs --out DIR")
    settings = settings_with(config, tau_max)
    sigma = kw.pop("imu_sigma_deg", None)
    if sigma is not None:
        if kw.get("noise") == "identified":
            raise ConfigError("--imu-sigma-deg conflicts with --noise identified (give one)")
        settings = replace_sigma(settings, sigma)
    kw["sigma_explicit"] = sigma is not None or config_sets_sigma(config)
    all_scenarios(settings)  # a [scenarios.NAME] with an unknown kind or key is an error here too
    with tempfile.TemporaryDirectory(prefix="cwstab-design-") as tmp:
        dest = out if out is not None else Path(tmp) / "design"
        return design_step(model, None, delay, dest, settings=settings, **kw)


def replace_sigma(settings: "Settings", sigma_deg: float) -> "Settings":
    """``settings`` with ``noise.imu_sigma_deg`` replaced (validated: ConfigError naming --imu-sigma-deg)."""
    import dataclasses

    from cwstab.errors import ConfigError
    from cwstab.validate import check_scalar

    s = check_scalar("--imu-sigma-deg", sigma_deg, low=0.0, low_open=True, high=90.0, error=ConfigError)
    return dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=s))


def print_design(run: "DesignRun", out: Path | None) -> None:
    """The review on stdout, its warnings on stderr, then what was written."""
    from cwstab.design.review_text import summary_lines

    for line in summary_lines(run.review):
        if not line.startswith("warning: "):
            typer.echo(line)
    for msg in run.review.warnings:
        print(f"cwstab: warning: {msg}", file=sys.stderr)
    if out is None:
        typer.echo(f"design {run.content_hash[:16]}: nothing written (--out DIR writes design.json and the C files)")
    else:
        typer.echo(f"design {run.content_hash[:16]}: wrote {', '.join(p.name for p in run.files)} to {out}")
    if run.target_summary is not None:
        typer.echo(run.target_summary)
    if run.target_failure is not None:  # the outputs are complete; the check on the target failed
        print(f"cwstab: error: {run.target_failure}", file=sys.stderr)
        raise SystemExit(1)


def register(app: typer.Typer) -> None:
    """Register ``design`` on ``app``."""

    @app.command("design", epilog=EPILOG)
    def design_cmd(
        model_arg: ModelArg = None,
        model: ModelOpt = None,
        out: OutOpt = None,
        config: ConfigOpt = None,
        delay: DelayOpt = None,
        tau_max: TauMaxOpt = None,
        double: DoubleOpt = False,
        target: TargetOpt = None,
        noise: NoiseOpt = "auto",
        imu_sigma_deg: SigmaOpt = None,
    ) -> None:
        """Design observer + MPC from a model, print the design review, export design.json and the C header."""
        from cwstab.errors import ConfigError

        if model_arg is not None and model is not None and model_arg != model:
            raise ConfigError(f"MODEL {model_arg} and --model {model}: two different models (give one)")
        run = run_design(
            model or model_arg,
            out,
            config,
            delay,
            tau_max,
            double=double,
            target=target,
            noise=noise,
            imu_sigma_deg=imu_sigma_deg,
        )
        print_design(run, out)
