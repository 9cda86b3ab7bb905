"""Issue 22 item 4: design defaults that scale with the plant (cwstab/design/defaults.py, docs/design.md)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.config import MPCSettings, Settings, load_settings, with_tau_max
from cwstab.config.scale import SCALED_KEYS
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.defaults import apply_defaults, plant_scales, resolve_defaults, review_grid, settling_scales
from cwstab.design.margins import GRID_FACTORS, GRID_TD_OFFSETS
from cwstab.errors import ConfigError
from cwstab.metrics import SettlingSpec
from cwstab.model import NOMINAL_J, NOMINAL_K, RollModel
from cwstab.steps.design import design_step

RIG = RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)
"""The tabletop rig of issue 22 (τmax 0.05 N·m)."""
SILVERBOX = RollModel(J=5.135e-6, K=1.018, B=2.309e-4, Td=0.0)
"""The identified Silverbox (71 Hz, τmax 0.1)."""
IDENTIFIED_WING = RollModel(J=6379.0, K=25503.0, B=3020.0, Td=1.0011)
"""The README's identified wing (within its bins: every default the wing's)."""


def _model_toml(path: Path, m: RollModel) -> Path:
    path.write_text(f"[model]\nJ = {m.J!r}\nK = {m.K!r}\nB = {m.B!r}\nTd = {m.Td!r}\n", encoding="utf-8")
    return path


@pytest.mark.parametrize("model", [RollModel.nominal(), IDENTIFIED_WING], ids=["nominal", "identified"])
def test_wing_defaults_are_the_paper_values_bit_for_bit(model: RollModel) -> None:
    loaded = load_settings(None)
    assert loaded.scaled == SCALED_KEYS
    resolved = apply_defaults(model, loaded)
    assert resolved.scaled == ()
    assert resolved.to_dict() == Settings().to_dict()  # every value, as floats compare: bit for bit
    assert resolved.digest() == Settings().digest()
    a = design_estimation_mpc(model, resolved)
    b = design_estimation_mpc(model, Settings())
    assert a.fingerprint() == b.fingerprint()
    assert resolved.observer.poles == (0.65, 0.7, 0.75)
    assert resolved.pid.Kp == 3200.0


def test_the_rules_reference_the_model_constants_and_the_paper_grid() -> None:
    from cwstab.design import defaults

    assert (defaults.NOMINAL_J, defaults.NOMINAL_K) == (NOMINAL_J, NOMINAL_K)
    g = review_grid(RollModel.nominal(), 0.1)
    assert g.factors == GRID_FACTORS
    assert g.td_offsets == GRID_TD_OFFSETS
    assert SettlingSpec(**settling_scales(RollModel.nominal(), Settings())) == SettlingSpec()


def test_rig_defaults_scale_with_tau_max_and_the_static_deflection() -> None:
    s = apply_defaults(RIG, with_tau_max(load_settings(None), 0.05))
    theta = 0.05 / 0.09  # the rig's static deflection, rad
    assert s.mpc.r_torque == pytest.approx((800 / 0.05) ** 2)
    assert s.mpc.q_theta == pytest.approx(2.4 * (800 / NOMINAL_K / theta) ** 2)  # ×2.4: very quiet
    assert s.mpc.theta_max_rad == pytest.approx(0.05 * theta / (800 / NOMINAL_K))
    assert s.safety.innovation_gate_floor_rad == pytest.approx(0.02 * theta / (800 / NOMINAL_K))
    assert s.observer.Q[2] == pytest.approx(3e8 * (0.05 / 800) ** 2)
    assert s.pid.Kp == pytest.approx(3200 * 0.02 / NOMINAL_J)  # same time scale T = 0.5 s as the wing
    # a short delay (Td/T = 0.092) and a very quiet sensor (noise ratio 0.0028): T/40, the observer's
    # continuous-time poles (6, 6, 2.6)/T, no wind filter, a 60-sample (0.75 s) horizon
    assert s.mpc.Ts == 0.0125
    assert s.mpc.Np == 60
    assert [complex(z).real for z in s.observer.poles] == pytest.approx([math.exp(-c / 40) for c in (6, 6, 2.6)])
    assert s.observer.wind_filter_tau_s == 0.0
    # the speed-up alone (a noisier sensor, noise ratio 0.004 > 0.0035): T/10, the observer and filter ×1.4
    given = with_tau_max(load_settings(None), 0.05)
    s = apply_defaults(RIG, replace(given, noise=replace(given.noise, imu_sigma_deg=0.143)))
    assert (s.mpc.Ts, s.mpc.Np) == (0.05, 30)
    assert s.mpc.q_theta == pytest.approx((800 / NOMINAL_K / theta) ** 2)
    assert [complex(z).real for z in s.observer.poles] == pytest.approx([z**0.7 for z in (0.65, 0.7, 0.75)])
    assert s.observer.wind_filter_tau_s == pytest.approx(0.3 / 1.4)


def test_time_scale_sets_ts_and_continuous_time_poles() -> None:
    sb = RollModel(J=5.13e-6, K=1.0176, B=2.31e-4, Td=0.0)  # the identified Silverbox (71 Hz)
    p = plant_scales(sb, 0.1, math.radians(0.1))
    assert p.T_from == "1/ωn"
    assert p.s == 0.005
    s = apply_defaults(sb, with_tau_max(load_settings(None), 0.1))
    assert s.mpc.Ts == pytest.approx(5e-4)
    assert s.pid.Ts == s.mpc.Ts
    assert s.observer.wind_filter_tau_s == pytest.approx(0.3 * 0.005 / 0.7)  # its noisy slow-down (loop_speed)
    slowed = [z ** (0.7 * (5e-4 / 2.5e-3) / 0.2) for z in (0.65, 0.7, 0.75)]  # s_i ×0.7 at Ts = T/5
    assert [complex(z).real for z in s.observer.poles] == pytest.approx(slowed)
    # an explicit Ts keeps the poles' continuous-time values: z = 0.65^(Ts / 0.1 s) on the wing
    given = load_settings(None)
    given = type(given)(mpc=MPCSettings(Ts=0.05), scaled=tuple(k for k in given.scaled if k != "mpc.Ts"))
    w = apply_defaults(RollModel.nominal(), given)
    assert w.mpc.Ts == 0.05
    assert w.pid.Ts == 0.05
    assert [complex(z).real for z in w.observer.poles] == pytest.approx([0.65**0.5, 0.7**0.5, 0.75**0.5])


def test_integrating_plant_uses_the_stated_angle_scale() -> None:
    emps = RollModel(J=94.8, K=0.0, B=207.4, Td=0.001)
    p = plant_scales(emps, 150.0, math.radians(0.1))
    assert p.integrating
    assert p.T_from == "J/B"
    assert p.T == 0.5
    assert p.theta == pytest.approx(150.0 * 0.25 / 94.8)
    with pytest.raises(ConfigError, match="no time scale"):
        plant_scales(RollModel(J=1.0, K=0.0, B=0.0, Td=0.0), 1.0, 0.0)


def test_explicit_values_win_and_old_configs_load(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[mpc]\nr_torque = 2.0\nTs = 0.05\n[pid]\nKp = 1.5\n", encoding="utf-8")
    given = with_tau_max(load_settings(cfg), 0.05)
    assert "mpc.r_torque" not in given.scaled
    assert "pid.Kp" not in given.scaled
    s = apply_defaults(RIG, given)
    assert (s.mpc.r_torque, s.mpc.Ts, s.pid.Kp, s.pid.Ts) == (2.0, 0.05, 1.5, 0.05)
    assert s.mpc.q_theta != 1.0  # the rest still scales
    assert apply_defaults(RIG, Settings()) == Settings()  # settings built in code: explicit, nothing scaled


def test_rig_design_with_no_config_is_stable_on_its_whole_grid(tmp_path: Path) -> None:
    model = _model_toml(tmp_path / "rig.toml", RIG)
    run = design_step(model, None, None, tmp_path / "d", settings=with_tau_max(load_settings(None), 0.05))
    g = run.review.grid
    assert run.review.stable
    assert g.n_unstable == 0, run.review.warnings
    assert not run.review.warnings
    assert max(g.Td_offsets) * run.design.Ts == pytest.approx(max(0.2 * 0.046, 0.1 * 0.05))  # 20 % Td, >= Ts/10
    md = (tmp_path / "d" / "design.md").read_text(encoding="utf-8")
    assert "## Defaults that scale with the plant" in md
    assert "| mpc.r_torque | 2.56e+08 |" in md


@pytest.mark.parametrize(
    ("model", "tau_max"),
    [
        (RollModel(J=5.135e-6, K=1.018, B=2.309e-4, Td=0.0), 0.1),  # the identified Silverbox, 71 Hz
        (RollModel(J=94.79, K=0.0, B=207.4, Td=0.001), 150.0),  # EMPS, integrating, designed with --delay 0.001
    ],
    ids=["silverbox", "emps"],
)
def test_real_plants_with_no_config_are_stable_on_their_grid(model: RollModel, tau_max: float, tmp_path: Path) -> None:
    path = _model_toml(tmp_path / "m.toml", model)
    run = design_step(path, None, None, tmp_path / "d", settings=with_tau_max(load_settings(None), tau_max))
    assert run.review.grid.n_unstable == 0
    assert not run.review.warnings


def test_review_grid_widens_with_the_identified_intervals() -> None:
    g = review_grid(RIG, 0.1, {"J": 0.02 * 0.25, "Td": 0.01})
    assert max(g.factors) == pytest.approx(1 + 1.96 * 0.25)
    assert min(g.factors) == pytest.approx(1 - 1.96 * 0.25)
    assert max(g.td_offsets) * 0.1 == pytest.approx(1.96 * 0.01)
    assert "95 %" in g.rule


def test_config_dump(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = _model_toml(tmp_path / "rig.toml", RIG)
    code, out, err = run_cli(["config", "--dump", "--model", str(model), "--tau-max", "0.05"], capsys)
    assert code == 0, err
    rows = {ln.split()[0]: ln for ln in out.splitlines()[1:]}
    assert "2.56e+08" in rows["mpc.r_torque"]
    assert "per (100 N·m)²" in rows["mpc.r_torque"]
    assert "scaled: 1 × (800 N·m / τmax)²" in rows["mpc.r_torque"]
    assert "scaled: 60 = 1.5 T at T/40 (very quiet" in rows["mpc.Np"]  # the rig's quiet sensor (noise ratio 0.0028)
    assert len(rows) > 60
    code, out, err = run_cli(["config"], capsys)
    assert code == 2
    assert err.strip().startswith("cwstab: error: config: nothing to do")
    assert not out


def test_config_dump_shows_what_tune_sweep_and_the_noise_choice_resolve(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The dump is what the steps run with: [tune] ranges and the sweep's scenarios in the rig's scale, the
    identified σ; a [tune] key the config sets keeps its value; the wing's dump keeps the wing's numbers."""
    model = _model_toml(tmp_path / "rig.toml", RIG)
    with model.open("a", encoding="utf-8") as fh:
        fh.write("\n[noise]\nangle_sigma_rad = 0.0005\nangle_ci95 = [0.00049, 0.00051]\n")
    config = tmp_path / "rig_config.toml"
    config.write_text("[tune]\nr_torque = [1.0, 2.0]\n", encoding="utf-8")
    code, out, err = run_cli(
        ["config", "--dump", "--model", str(model), "--tau-max", "0.05", "--config", str(config)], capsys
    )
    assert code == 0, err
    rows = {ln.split()[0]: ln for ln in out.splitlines()[1:]}
    assert "step_50pct" in rows["sweep.scenarios"]
    assert "step_15lb" not in rows["sweep.scenarios"]
    assert "'step_50pct'" in rows["tune.ensemble_scenario"]
    assert "[40, 480]" in rows["tune.Np"]  # the wing's [5, 60] × (T/Ts)/5 at the very quiet T/40
    assert "scaled:" in rows["tune.Np"]
    assert "[1, 2]" in rows["tune.r_torque"]
    assert "given" in rows["tune.r_torque"]
    assert f"{math.degrees(0.0005):.6g}" in rows["noise.imu_sigma_deg"]
    assert "identified" in rows["noise.imu_sigma_deg"]
    code, out, err = run_cli(["config", "--dump"], capsys)
    assert code == 0, err
    rows = {ln.split()[0]: ln for ln in out.splitlines()[1:]}
    assert "[5, 60]" in rows["tune.Np"]
    assert "step_15lb" in rows["sweep.scenarios"]
    assert "'step_15lb'" in rows["tune.ensemble_scenario"]


def test_resolve_defaults_lists_every_scaled_key_once() -> None:
    _, defaults = resolve_defaults(RIG, 0.05, math.radians(0.1))
    assert tuple(d.key for d in defaults) == SCALED_KEYS
    assert all(d.unit and d.rule for d in defaults)


def test_short_delay_speed_up_is_a_rule_of_dimensionless_ratios() -> None:
    from cwstab.design.defaults import loop_speed, very_quiet

    sigma = math.radians(0.1)
    rig = plant_scales(RIG, 0.05, sigma)
    assert (rig.speed, rig.per_T, rig.quiet) == (1.4, 40, True)  # very quiet (noise ratio 0.0028): T/40
    assert rig.delay_ratio == pytest.approx(0.046 / 0.5)
    assert rig.noise_ratio == pytest.approx(sigma * 0.02 / (0.05 * 0.25))
    a, b = 0.01, 1e-6  # time ×a, torque ×b: the same ratios, so the same rule
    small_rig = RollModel(J=0.02 * b * a * a, K=0.09 * b, B=0.006 * b * a, Td=0.046 * a)
    small = plant_scales(small_rig, 0.05 * b, sigma)
    assert (small.speed, small.per_T, small.quiet) == (1.4, 40, True)
    assert small.delay_ratio == pytest.approx(rig.delay_ratio, rel=1e-12)
    s_small = apply_defaults(small_rig, with_tau_max(load_settings(None), 0.05 * b))
    s_rig = apply_defaults(RIG, with_tau_max(load_settings(None), 0.05))
    assert s_small.mpc.Ts == pytest.approx(a * s_rig.mpc.Ts, rel=1e-12)
    assert s_small.observer.poles == pytest.approx(s_rig.observer.poles, rel=1e-12)
    for model, tau in ((RollModel.nominal(), 800.0), (IDENTIFIED_WING, 800.0)):
        p = plant_scales(model, tau, sigma)  # the wing (Td/T = 2): unchanged
        assert (p.speed, p.per_T) == (1.0, 5)
    sb = plant_scales(SILVERBOX, 0.1, sigma)  # no delay, noise ratio 0.014: the noisy slow-down, at T/5
    assert sb.noise_ratio == pytest.approx(0.0143, abs=1e-4)
    assert (sb.speed, sb.per_T) == (0.7, 5)
    emps = plant_scales(RollModel(J=94.79, K=0.0, B=207.4, Td=0.001), 150.0, sigma)
    assert (emps.speed, emps.per_T, emps.quiet) == (1.4, 10, False)  # noise ratio 0.0044 > 0.0035: not very quiet
    assert not sb.quiet
    assert plant_scales(SILVERBOX, 0.1, 0.0).per_T == 10  # noise-free: very quiet, but T/40 < mpc.Ts's 0.1 ms
    assert very_quiet(0.25, 0.0035)
    assert not very_quiet(0.26, 0.0035)
    assert not very_quiet(0.0, 0.0036)
    assert loop_speed(1.0, 0.0) == (1.0, 5)
    assert loop_speed(0.25, 0.005) == (1.4, 10)
    assert loop_speed(0.625, 0.0) == (pytest.approx(1.2), 5)  # half way along the ramp; T/5 above Td/T = 0.5
    assert loop_speed(0.0, 0.0075) == (pytest.approx(1.2), 10)
    assert loop_speed(0.0, 0.01) == (1.0, 5)
    assert loop_speed(0.0, 0.01125) == (pytest.approx(0.85), 5)  # half way to the slow-down
    assert loop_speed(0.625, 1.0) == (pytest.approx(0.85), 5)
    assert loop_speed(1.0, 1.0) == loop_speed(2.0, 0.056) == (1.0, 5)  # a delay of T or more: the wing's speed


@pytest.mark.slow
def test_rig_very_quiet_rule_settles_a_half_tau_max_step_within_2_5_oracles(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 22's criterion on the rig: its default MPC settles a 50 % τmax step within 2.5× the oracle's least
    settling time (sampled and reacting at T/5), faster than the short-delay speed-up alone and the wing's speed."""
    from cwstab.compare.run import run_compare
    from cwstab.design import defaults
    from cwstab.limit import scenario_limit
    from cwstab.simulate.scenarios import scenario_from_mapping

    table = {"kind": "torque_steps", "times_s": [2.0], "torques_Nm": [0.025], "duration_s": 32.0}
    given = with_tau_max(load_settings(None), 0.05)

    def settle(s: Settings) -> float:
        s = replace(s, mpc=replace(s.mpc, qp_backend="daqp"), scenarios={"half": table})  # the QP's fast path
        spec = SettlingSpec(**settling_scales(RIG, s))
        res = run_compare(RIG, s, ["half"], ["mpc_constrained"], workers=1, settling=spec)
        return res.metrics[("half", "mpc_constrained")].settling_time_s

    quiet = apply_defaults(RIG, given)
    monkeypatch.setattr(defaults, "NOISE_QUIET", 0.0)  # the rule without the very quiet loop: the speed-up alone
    fast = apply_defaults(RIG, given)
    monkeypatch.setattr(defaults, "SPEED_MAX", 1.0)  # and without the speed-up (T/5, the wing's speed)
    slow = apply_defaults(RIG, given)
    assert (quiet.mpc.Ts, fast.mpc.Ts, slow.mpc.Ts) == (0.0125, 0.05, 0.1)
    t_quiet, t_fast, t_slow = settle(quiet), settle(fast), settle(slow)
    base = replace(slow, scenarios={"half": table})
    spec = SettlingSpec(**settling_scales(RIG, base))
    oracle = scenario_limit(RIG, base, scenario_from_mapping("half", table), 0.1, spec).settling_time_s
    assert t_fast < 0.75 * t_slow, (t_fast, t_slow)  # measured 1.85 s against 2.6 s
    assert t_quiet < 0.75 * t_fast, (t_quiet, t_fast)  # measured 1.2375 s
    assert t_quiet <= 2.5 * oracle, (t_quiet, oracle)  # oracle 0.5 s (docs/design.md)


def test_silverbox_slow_down_settles_a_half_tau_max_step_on_every_noise_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    from cwstab.compare.run import run_compare
    from cwstab.design import defaults

    table = {"kind": "torque_steps", "times_s": [0.01], "torques_Nm": [0.05], "duration_s": 0.16}
    given = with_tau_max(load_settings(None), 0.1)

    def worst(s: Settings) -> float:
        out = []
        for seed in (0, 1, 2):
            mpc = replace(s.mpc, qp_backend="daqp")  # the fast QP path (the same law; cvxpy takes 30 s here)
            run = replace(s, mpc=mpc, scenarios={"half": table}, noise=replace(s.noise, seed=seed))
            spec = SettlingSpec(**settling_scales(SILVERBOX, run))
            res = run_compare(SILVERBOX, run, ["half"], ["mpc_constrained"], workers=1, settling=spec)
            out.append(res.metrics[("half", "mpc_constrained")].settling_time_s)
        return max(out)

    slowed = apply_defaults(SILVERBOX, given)
    monkeypatch.setattr(defaults, "SPEED_MIN", 1.0)  # the rule without the noisy slow-down (the wing's speed)
    wing_speed = apply_defaults(SILVERBOX, given)
    assert slowed.mpc.Ts == wing_speed.mpc.Ts == 5e-4
    t_slow, t_wing = worst(slowed), worst(wing_speed)
    assert t_slow <= 0.03, t_slow  # measured 0.019 s in the bench (noise seeds 0-2: 0.019, 0.0165, 0.017 s)
    assert t_slow < 0.5 * t_wing, (t_slow, t_wing)  # the wing's speed: 0.115, 0.0135, 0.1415 s
