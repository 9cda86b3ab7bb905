"""Defaults that scale with the plant (issue 22 item 4, ``make bench``): ``cwstab design model.toml --tau-max X``
with no config on four identified plants — the Silverbox, the EMPS axis, a simulated tabletop rig and the wing.

Per plant: the scaled Ts and time scale, the review grid (points, unstable), the nominal margins, and a 50 % τmax
torque step: the constrained MPC's settling time against the oracle's least settling time (``cwstab limit``),
with the settling band of :func:`cwstab.design.defaults.settling_scales`. The reference oracle is sampled at the
plant's base rate T/5 and reacts one such sample late, whatever Ts the design chose (the oracle at reaction 0
and at the design's Ts are printed too: on a short-delay plant they never leave the noise band). Next to it the
honest yardstick, the causal limit (``cwstab limit --causal-chatter``): the least settle any linear controller
at the design's Ts reaches through the noisy angle with at most the default design's torque chatter (its
steady-state RMS from the IMU noise, :func:`chatter`); it needs a stable plant, so EMPS (K = 0) has none.
The claims: every grid point stable (exit 1 otherwise) and MPC / oracle(T/5) at most 2.5 (printed per plant:
met, or why not — the causal limit itself beyond 2.5× the oracle, or reachable but not met — and whether
the MPC is within 2.5× the causal limit; docs/design.md).

τmax: the largest |input| of each real log, rounded (Silverbox 0.1 V, EMPS 150 N), the rig's 0.05 N·m and the
wing's 800 N·m. The EMPS axis is integrating (K = 0) and its delay is not identifiable by inverse dynamics:
it is designed with ``--delay 0.001`` (one sample of its 1 kHz log), its angle scale τmax·T²/J.
"""

from __future__ import annotations

import contextlib
import io
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.linalg

from cwstab.artifacts.design_json import load_design
from cwstab.cli import main as cli
from cwstab.compare.run import run_compare
from cwstab.config import Settings, load_settings, with_tau_max
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.defaults import plant_scales, settling_scales
from cwstab.design.loop import closed_loop, mpc_realisation, plant_from_discrete
from cwstab.limit import causal_limit, scenario_limit
from cwstab.metrics import SettlingSpec
from cwstab.model import RollModel
from cwstab.simulate.scenarios import scenario_from_mapping
from cwstab.steps.design import design_step

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
T_REF_SAMPLES = 5
"""The reference oracle samples and reacts at T/5 (the wing's rate in units of its time scale T)."""
RATIO_MAX = 2.5
"""The claim: the MPC settles the 50 % τmax step within this factor of the oracle's least settling time."""


def chatter(design: EstimationMPCDesign, sigma_rad: float) -> float:
    """Steady-state RMS of the torque command from white IMU noise of σ (rad) on the nominal loop, N·m
    (the causal limit's chatter ``σ‖q‖₂`` of this controller; inf for an unstable nominal loop)."""
    loop = closed_loop(mpc_realisation(design), plant_from_discrete(design.dm))
    M = loop.A[0]
    if float(np.max(np.abs(np.linalg.eigvals(M)))) >= 1.0:
        return math.inf
    n = loop.B[0][:, loop.inputs.index("imu_noise")]
    r = loop.C[loop.outputs.index("tau_m")]
    P = scipy.linalg.solve_discrete_lyapunov(M, np.outer(n, n) * sigma_rad**2)
    return float(math.sqrt(max(float(r @ P @ r), 0.0)))


def detection_time(model: RollModel, settings: Settings, spec: SettlingSpec, t0: float, step: float) -> float:
    """Time (s) after the step at ``t0`` until the constrained MPC's wind estimate reaches half the ``step``
    (N·m), on a noise-free run with the same band (the observer's detection time; inf: never)."""
    sigma = math.radians(settings.noise.imu_sigma_deg)
    clean = replace(settings, noise=replace(settings.noise, imu_sigma_deg=0.0))
    band = replace(spec, min_band_m=max(spec.min_band_m, spec.noise_factor * sigma * settings.wing.arm_m))
    run = run_compare(model, clean, ["step_half_tau"], ["mpc_constrained"], workers=1, settling=band)
    r = run.runs[("step_half_tau", "mpc_constrained")]
    t, w = np.asarray(r.t), np.asarray(r.tau_w_hat)
    k = np.flatnonzero((t > t0) & (w >= 0.5 * step))
    return float(t[k[0]] - t0) if k.size else math.inf


def _cli(argv: list[str]) -> None:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            cli(argv)
        except SystemExit as exc:
            if exc.code not in (0, None):
                raise RuntimeError(f"cwstab {' '.join(argv)}: {err.getvalue().strip()}") from None


def identified(work: Path, plant: str = "") -> list[tuple[str, Path, float, float | None]]:
    """(name, model.toml, τmax, --delay) of each plant whose name starts with ``plant``, identified from its
    log in ``work``."""
    sb, emps = DATA / "silverbox", DATA / "emps"
    out: list[tuple[str, Path, float, float | None]] = []
    if "silverbox".startswith(plant):
        _cli(["identify", str(sb / "silverbox_multisine.csv"), "--validate", str(sb / "silverbox_arrow_low.csv"),
              "--out", str(work / "silverbox.toml")])  # fmt: skip
        out.append(("silverbox", work / "silverbox.toml", 0.1, None))
    if "emps (K = 0)".startswith(plant):
        _cli(["identify", str(emps / "emps_main.csv"), "--validate", str(emps / "emps_pulses.csv"), "--method",
              "inverse-dynamics", "--coulomb", "--no-stiffness", "--out", str(work / "emps.toml")])  # fmt: skip
        out.append(("emps (K = 0)", work / "emps.toml", 150.0, 0.001))
    if "tabletop rig".startswith(plant):
        rig = ["--J", "0.02", "--K", "0.09", "--B", "0.006", "--Td", "0.046"]
        _cli(["simulate-log", str(work / "rig.csv"), "--kind", "steps", "--motor-nm", "0.018", "--rate", "500",
              "--duration", "60", "--hold-min", "4", "--hold-max", "8", *rig])  # fmt: skip
        _cli(["identify", str(work / "rig.csv"), "--out", str(work / "rig.toml")])
        out.append(("tabletop rig", work / "rig.toml", 0.05, None))
    if "wing".startswith(plant):
        logs = sorted((ROOT / "data").glob("*.csv"))
        fitted = [str(p) for p in logs if not p.name.startswith("validation")]
        held = [a for p in logs if p.name.startswith("validation") for a in ("--validate", str(p))]
        _cli(["identify", *fitted, *held, "--out", str(work / "wing.toml")])
        out.append(("wing", work / "wing.toml", 800.0, None))
    return out


def vary(settings: Settings, variant: str, T: float) -> Settings:
    """``settings`` with a variant applied: comma-separated ``key=factor`` with key ``ts`` (the sample time
    ×factor, the placed poles re-discretised at it), ``np`` (the horizon ×factor, rounded), ``poles`` (the
    observer's continuous-time poles ×factor), ``wf`` (the wind filter's time constant ×factor), ``r`` / ``q``
    (the MPC's torque / angle weight ×factor), ``seed`` (the IMU noise seed = factor), ``sigma`` (the IMU σ
    ×factor, the design unchanged but for a Kalman R), ``kalman`` (a steady-state Kalman observer: R = σ², the
    wind a random walk of ``(factor·τmax)²·Ts/T`` per sample, θ and θ' process noise 1e-6 σ² and 1e-6 (σ/Ts)²),
    ``c=a/b/c`` (the observer's continuous-time poles −(a, b, c)/T, at the Ts so far) or ``wfT`` (the wind
    filter's time constant = factor·T); applied in order; ``T`` is the plant's time scale, s."""
    ob, mpc, pid, noise = settings.observer, settings.mpc, settings.pid, settings.noise
    kal = 0.0
    for part in filter(None, variant.split(",")):
        key, _, text = part.partition("=")
        if key == "c":
            cs = [float(c) for c in text.split("/")]
            ob = replace(ob, poles=tuple(complex(math.exp(-c * mpc.Ts / T)) for c in cs))
            continue
        f = float(text)
        if key == "wfT":
            ob = replace(ob, wind_filter_tau_s=f * T)
        elif key == "ts":
            mpc, pid = replace(mpc, Ts=mpc.Ts * f), replace(pid, Ts=pid.Ts * f)
            ob = replace(ob, poles=tuple(complex(z**f) for z in ob.poles))
        elif key == "np":
            mpc = replace(mpc, Np=max(1, round(mpc.Np * f)))
        elif key == "poles":
            ob = replace(ob, poles=tuple(complex(z**f) for z in ob.poles))
        elif key == "wf":
            ob = replace(ob, wind_filter_tau_s=ob.wind_filter_tau_s * f)
        elif key == "r":
            mpc = replace(mpc, r_torque=mpc.r_torque * f)
        elif key == "q":
            mpc = replace(mpc, q_theta=mpc.q_theta * f)
        elif key == "seed":
            noise = replace(noise, seed=int(f))
        elif key == "sigma":
            noise = replace(noise, imu_sigma_deg=noise.imu_sigma_deg * f)
        elif key == "kalman":
            kal = f
        else:
            keys = "ts, np, poles, wf, wfT, c, r, q, seed, sigma, kalman"
            raise SystemExit(f"bench_design_defaults: unknown variant key {key!r} ({keys})")
    if kal > 0.0:
        sigma = max(math.radians(noise.imu_sigma_deg), 1e-12)
        qw = (kal * settings.wing.tau_max_Nm) ** 2 * mpc.Ts / T
        ob = replace(ob, method="kalman", R=sigma * sigma, Q=(1e-6 * sigma**2, 1e-6 * (sigma / mpc.Ts) ** 2, qw))
    return replace(settings, observer=ob, mpc=mpc, pid=pid, noise=noise, scaled=())


def resigma(settings: Settings, variant: str) -> Settings:
    """``settings`` with a variant's ``sigma`` factor applied again (the design step chooses the identified σ of
    model.toml over the given one: the variant's sensor is noisier than the one the design was identified with)."""
    for part in filter(None, variant.split(",")):
        key, _, text = part.partition("=")
        if key == "sigma":
            settings = replace(
                settings, noise=replace(settings.noise, imu_sigma_deg=settings.noise.imu_sigma_deg * float(text))
            )
    return settings


def row(name: str, path: Path, tau_max: float, delay: float | None, work: Path, variant: str = "") -> dict[str, object]:
    """Design with no config (or the default design with ``variant``, :func:`vary`), review it, and race its
    constrained MPC against the oracle on a 50 % τmax step."""
    given = with_tau_max(load_settings(None), tau_max)
    out = work / f"design-{path.stem}"
    run = design_step(path, None, delay, out, settings=given)
    settings = load_design(out / "design.json").settings  # as designed: the chosen σ, the resolved defaults
    if variant:
        T = plant_scales(run.design.model, tau_max, math.radians(settings.noise.imu_sigma_deg)).T
        tag = "".join(c if c.isalnum() else "_" for c in variant)
        vdir = work / f"variant-{path.stem}-{tag}"
        run = design_step(path, None, delay, vdir, settings=vary(settings, variant, T))
        settings = resigma(load_design(vdir / "design.json").settings, variant)
        name = f"{name} {variant}"
    model = run.design.model
    p = plant_scales(model, tau_max, math.radians(settings.noise.imu_sigma_deg))
    t0, span = 4.0 * p.T, 60.0 * p.T
    table = {"kind": "torque_steps", "times_s": [t0], "torques_Nm": [0.5 * tau_max], "duration_s": t0 + span}
    sc = scenario_from_mapping("step_half_tau", table)
    spec = SettlingSpec(**settling_scales(model, settings))
    settings = type(settings)(**{**settings.__dict__, "scenarios": {"step_half_tau": table}})
    res = run_compare(model, settings, ["step_half_tau"], ["mpc_constrained"], workers=1, settling=spec)
    mpc = res.metrics[("step_half_tau", "mpc_constrained")].settling_time_s
    detect = detection_time(model, settings, spec, t0, 0.5 * tau_max)
    # the observer's share: the oracle at the design's Ts reacting as late as the wind estimate reaches half the step
    late = scenario_limit(model, settings, sc, detect, spec).settling_time_s
    lates = [scenario_limit(model, settings, sc, k * settings.mpc.Ts, spec).settling_time_s for k in (2, 4)]
    oracle0 = scenario_limit(model, settings, sc, 0.0, spec).settling_time_s
    # the reference: the oracle sampled at the plant's base rate T/5 and reacting one such sample late, the same
    # for every design of the plant (at a design's own faster Ts it reacts sooner and on a short-delay plant
    # never leaves the noise band: a ratio to it measures the sample time, not the controller)
    base = T_REF_SAMPLES
    at_base = replace(settings, mpc=replace(settings.mpc, Ts=p.T / base))
    oracle = scenario_limit(model, at_base, sc, p.T / base, spec).settling_time_s
    oracle_ts = scenario_limit(model, settings, sc, settings.mpc.Ts, spec).settling_time_s
    sigma = math.radians(settings.noise.imu_sigma_deg)
    ch = chatter(run.design, sigma)
    # the honest yardstick: the least settle any LTI controller at the design's Ts reaches through the noisy
    # angle with at most this design's torque chatter (the Youla SOCP needs a stable plant: K, B > 0)
    causal = (
        causal_limit(model, settings, sc, min(ch, tau_max), spec=spec).settling_time_s
        if model.K > 0 and model.B > 0 and math.isfinite(ch)
        else math.nan
    )
    g = run.review.grid
    ratio = mpc / oracle if oracle > 0 else math.inf
    return {
        "plant": name,
        "J": model.J,
        "K": model.K,
        "B": model.B,
        "Td": model.Td,
        "tau_max": tau_max,
        "Ts": settings.mpc.Ts,
        "T": p.T,
        "speed": p.speed * math.prod(float(v[6:]) for v in variant.split(",") if v.startswith("poles=")),
        "grid": f"{g.radius.size - g.n_unstable}/{g.radius.size}",
        "unstable": g.n_unstable,
        "gm": run.review.gain_margin_up,
        "warnings": len(run.review.warnings),
        "chatter": ch,
        "mpc": mpc,
        "oracle0": oracle0,
        "oracle": oracle,
        "oracle_ts": oracle_ts,
        "causal": causal,
        "detect": detect,
        "late": late,
        "lates": lates,
        "ratio": ratio,
        "ratio_causal": mpc / causal if causal > 0 else math.nan,
        "claim": claim(ratio, causal / oracle if oracle > 0 else math.nan, mpc / causal if causal > 0 else math.nan),
    }


def claim(ratio: float, causal_ratio: float, ratio_causal: float) -> str:
    """Which claim a plant meets: the 2.5× oracle one, or why not (the causal limit's own ratio), and the
    MPC's distance from the causal limit."""
    if ratio <= RATIO_MAX:
        return f"<= {RATIO_MAX:g}× oracle"
    if math.isnan(causal_ratio):
        return "no causal limit (K = 0): documented answer"
    if causal_ratio > RATIO_MAX:
        why = f"unreachable: causal limit {causal_ratio:.2g}× oracle"
    else:
        why = f"reachable (causal {causal_ratio:.2g}× oracle), not met"
    return why + (f"; <= {RATIO_MAX:g}× causal" if ratio_causal <= RATIO_MAX else "")


def quick(name: str, path: Path, tau_max: float, delay: float | None, work: Path, variant: str) -> str:
    """One line for ``--quick``: the default design with ``variant`` (:func:`vary`), its review (upper gain
    margin, delay margin, grid, warnings), chatter, and the 50 % τmax step's settle on noise seeds 0, 1, 2 with
    the DAQP QP (the same law as cvxpy's, faster), the detection time and the oracle at T/5 (no causal limit)."""
    given = with_tau_max(load_settings(None), tau_max)
    run = design_step(path, None, delay, work / f"design-{path.stem}", settings=given)
    settings = load_design(work / f"design-{path.stem}" / "design.json").settings
    model = run.design.model
    p = plant_scales(model, tau_max, math.radians(settings.noise.imu_sigma_deg))
    if variant:
        tag = "".join(c if c.isalnum() else "_" for c in variant)
        run = design_step(path, None, delay, work / f"quick-{tag}", settings=vary(settings, variant, p.T))
        settings = resigma(load_design(work / f"quick-{tag}" / "design.json").settings, variant)
    t0 = 4.0 * p.T
    table = {"kind": "torque_steps", "times_s": [t0], "torques_Nm": [0.5 * tau_max], "duration_s": t0 + 60.0 * p.T}
    settings = replace(settings, mpc=replace(settings.mpc, qp_backend="daqp"), scenarios={"step_half_tau": table})
    spec = SettlingSpec(**settling_scales(model, settings))
    settles = []
    for seed in (0, 1, 2):
        s = replace(settings, noise=replace(settings.noise, seed=seed))
        res = run_compare(model, s, ["step_half_tau"], ["mpc_constrained"], workers=1, settling=spec)
        settles.append(res.metrics[("step_half_tau", "mpc_constrained")].settling_time_s)
    detect = detection_time(model, settings, spec, t0, 0.5 * tau_max)
    sc = scenario_from_mapping("step_half_tau", table)
    at_base = replace(settings, mpc=replace(settings.mpc, Ts=p.T / T_REF_SAMPLES))
    oracle = scenario_limit(model, at_base, sc, p.T / T_REF_SAMPLES, spec).settling_time_s
    rv, ch = run.review, chatter(run.design, math.radians(settings.noise.imu_sigma_deg))
    g = rv.grid
    return (
        f"{name} {variant or 'default'}: Ts {settings.mpc.Ts:g} s, GM up {rv.gain_margin_up:.3g}, delay margin "
        f"{rv.delay_margin_s:.3g} s, grid {g.radius.size - g.n_unstable}/{g.radius.size}, {len(rv.warnings)} warnings, "
        f"chatter {ch:.3g} N·m ({100 * ch / tau_max:.2g} % τmax), settle seeds 0/1/2 "
        + "/".join(f"{t:.4g}" for t in settles)
        + f" s (/ oracle {oracle:.4g} s: "
        + "/".join(f"{t / oracle:.2f}" for t in settles)
        + f"), wind estimate at half the step {detect:.4g} s"
    )


def main() -> None:
    """Print the table; exit 1 when a claim fails.

    ``bench_design_defaults.py --variant PLANT VARIANT ...`` prints the rows of one plant (a prefix of its name:
    silverbox, emps, tabletop, wing) with each variant of :func:`vary` applied to its default design instead;
    ``--quick PLANT VARIANT ...`` one line per variant (:func:`quick`: three noise seeds, no causal limit).
    """
    t_start = time.perf_counter()
    args = sys.argv[1:]
    if args[:1] == ["--quick"] and len(args) > 2:
        with tempfile.TemporaryDirectory(prefix="bench-defaults-") as tmp:
            for case in identified(Path(tmp), args[1]):
                for v in args[2:]:
                    print(quick(*case, Path(tmp), v), flush=True)
        print(f"({time.perf_counter() - t_start:.0f} s)")
        return
    plant, variants = (args[1], args[2:]) if args[:1] == ["--variant"] and len(args) > 2 else ("", [""])
    with tempfile.TemporaryDirectory(prefix="bench-defaults-") as tmp:
        work = Path(tmp)
        cases = identified(work, plant)
        rows = [row(*case, work, variant=v) for case in cases for v in variants]
    head = f"{'plant':<14} {'J':>9} {'K':>9} {'B':>9} {'Td s':>8} {'τmax':>6} {'Ts s':>7} {'speed':>5}"
    head += f" {'grid stable':>12} {'GM up':>6} {'warn':>4} {'chatter':>9} {'MPC s':>7} {'orcl T/5':>8}"
    print(head + f" {'causal':>7} {'MPC/or':>6} {'MPC/ca':>6}  claim")
    bad, slow = [], []
    for r in rows:
        print(
            f"{r['plant']:<14} {r['J']:>9.4g} {r['K']:>9.4g} {r['B']:>9.4g} {r['Td']:>8.3g} {r['tau_max']:>6g} "
            f"{r['Ts']:>7g} {r['speed']:>5.3g} {r['grid']:>12} {r['gm']:>6.3g} {r['warnings']:>4} {r['chatter']:>9.3g} "
            f"{r['mpc']:>7.4g} {r['oracle']:>8.4g} {r['causal']:>7.4g} {r['ratio']:>6.2f} {r['ratio_causal']:>6.2f}  "
            f"{r['claim']}"
        )
        if r["unstable"]:
            bad.append(str(r["plant"]))
        if not r["ratio"] <= RATIO_MAX:  # type: ignore[operator]
            slow.append(str(r["plant"]))
    print("oracle at reaction 0 / at the design's Ts (reacting one Ts late): " + ", ".join(
        f"{r['plant']} {r['oracle0']:.4g} / {r['oracle_ts']:.4g} s" for r in rows))  # fmt: skip
    print("oracle at the design's Ts reacting 2 / 4 Ts late: " + ", ".join(
        f"{r['plant']} {r['lates'][0]:.4g} / {r['lates'][1]:.4g} s" for r in rows))  # type: ignore[index]  # fmt: skip
    print("wind estimate at half the step (noise-free) / the oracle reacting that late / MPC: " + ", ".join(
        f"{r['plant']} {r['detect']:.4g} / {r['late']:.4g} / {r['mpc']:.4g} s" for r in rows))  # fmt: skip
    print(f"claim: stable on the whole review grid: {'FAILED for ' + ', '.join(bad) if bad else 'met'}")
    verdict = "NOT met for " + ", ".join(slow) if slow else "met"
    print(f"claim: MPC settle <= {RATIO_MAX:g} × oracle (sampled and reacting at T/5): {verdict}")
    print(f"({time.perf_counter() - t_start:.0f} s)")
    if bad:
        sys.exit(1)


if __name__ == "__main__":
    main()
