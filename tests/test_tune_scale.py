"""Issue 22: ``cwstab tune``'s search space in the plant's own scale (cwstab/tune/scale.py, docs/tune.md)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.config import Settings, TuneSettings, load_settings, with_tau_max
from cwstab.design.defaults import apply_defaults
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.tune.scale import PLANT_KEYS, RANGE_KEYS, plant_tune, space_lines, tune_keys_given
from cwstab.tune.space import search_space
from cwstab.tune.study import read_trials, run_study

WING = RollModel.nominal()
IDENTIFIED_WING = RollModel(J=6379.0, K=25503.0, B=3020.0, Td=1.0011)
RIG = RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)
"""The simulated tabletop rig of tests/data/rig (τmax 0.05 N·m, encoder σ 0.05°)."""
A, B = 0.01, 1e-6
"""Time ×A, torque ×B."""


def scaled(m: RollModel, a: float, b: float) -> RollModel:
    """``m`` with time ×a and torque ×b."""
    assert m.Td is not None
    return RollModel(m.J * b * a * a, m.K * b, m.B * b * a, m.Td * a)


def resolved(model: RollModel, tau_max: float, sigma_deg: float = 0.1, config: Path | None = None) -> Settings:
    """The settings ``cwstab tune`` searches from: the design defaults, then the [tune] space, for ``model``."""
    s = with_tau_max(load_settings(config), tau_max)
    s = dataclasses.replace(s, noise=dataclasses.replace(s.noise, imu_sigma_deg=sigma_deg))
    return plant_tune(model, apply_defaults(model, s), tune_keys_given(config))


@pytest.mark.parametrize("model", [WING, IDENTIFIED_WING], ids=["nominal", "identified"])
def test_the_wing_searches_todays_space(model: RollModel) -> None:
    tune = resolved(model, 800.0).tune
    today = TuneSettings()
    for key in PLANT_KEYS:
        got, want = getattr(tune, key), getattr(today, key)
        if isinstance(want, tuple):
            assert len(got) == len(want), key
            assert all(math.isclose(g, w, rel_tol=1e-12, abs_tol=0.0) for g, w in zip(got, want, strict=True)), key
        else:
            assert got == want, key
    assert search_space(tune) == search_space(today)


def _ranges(t: TuneSettings) -> dict[str, tuple[float, ...]]:
    return {k: tuple(getattr(t, k)) for k in RANGE_KEYS}


@pytest.mark.parametrize(
    ("model", "tau_max", "sigma_deg"), [(WING, 800.0, 0.1), (RIG, 0.05, 0.05)], ids=["wing", "rig"]
)
def test_time_and_torque_scaling_maps_the_space(model: RollModel, tau_max: float, sigma_deg: float) -> None:
    """Time ×A, torque ×B: the same horizons in samples and poles per sample, weights ×B^∓2, times ×A."""
    big = resolved(model, tau_max, sigma_deg)
    small = resolved(scaled(model, A, B), tau_max * B, sigma_deg)
    assert small.mpc.Ts == pytest.approx(A * big.mpc.Ts, rel=1e-12)
    rb, rs = _ranges(big.tune), _ranges(small.tune)
    factor = {
        "Np": 1.0,
        "q_theta": 1.0,  # per (1 mrad)²: the angle scale τmax/K is unchanged
        "r_torque": 1.0 / B**2,  # per (100 N·m)²
        "poles": 1.0,
        "kalman_q_tau": B**2,  # (N·m)²
        "kalman_r": 1.0,  # rad²
        "wind_filter_tau_s": A,
        "rate_tau_s": A,
        "kalman_q_rate": B**2 / A**2,  # (N·m/s)²
    }
    for key, f in factor.items():
        assert rs[key] == pytest.approx(tuple(f * v for v in rb[key]), rel=1e-9), key
    assert small.tune.grid_td_samples == pytest.approx(big.tune.grid_td_samples, rel=1e-12)
    assert small.tune.ensemble_scenario == "step_50pct"  # a scaled wing is not the paper's wing (plant_scenarios)


def test_the_rigs_space_is_the_wings_under_the_plant_map() -> None:
    """Each range relative to the plant's default design is the wing's relative to the wing's.

    At σ 0.15° (noise ratio 0.0042): the rig's default is then the plant map of the wing's (T/10, ×1.4); with a
    quieter sensor (noise ratio <= 0.0035) its default leaves the map on purpose (T/40, the angle weight ×2.4, no
    wind filter, its own observer poles: docs/design.md, "Tabletop rig"), the [tune] space does not."""
    w, r = resolved(WING, 800.0), resolved(RIG, 0.05, 0.15)
    assert r.mpc.r_torque == pytest.approx(2.56e8)  # (800 N·m / 0.05 N·m)²: the rig's default, not the wing's 1
    for key, default in (
        ("q_theta", lambda s: s.mpc.q_theta),
        ("r_torque", lambda s: s.mpc.r_torque),
        ("kalman_q_tau", lambda s: s.observer.Q[2]),
        ("kalman_r", lambda s: s.observer.R),
        ("wind_filter_tau_s", lambda s: s.observer.wind_filter_tau_s),
        ("rate_tau_s", lambda s: s.observer.rate_tau_s),
    ):
        rel_w = [v / default(w) for v in getattr(w.tune, key)]
        rel_r = [v / default(r) for v in getattr(r.tune, key)]
        assert rel_r == pytest.approx(rel_w, rel=1e-12), key
    # poles: the same continuous-time multiples of the default's slowest pole
    zw, zr = abs(complex(w.observer.poles[-1])), abs(complex(r.observer.poles[-1]))
    assert [math.log(z) / math.log(zr) for z in r.tune.poles] == pytest.approx(
        [math.log(z) / math.log(zw) for z in w.tune.poles], rel=1e-9
    )
    # the horizon: the same multiples of the time scale (the rig is sampled at T/10, the wing at T/5)
    assert [n * r.mpc.Ts for n in r.tune.Np] == pytest.approx([n * w.mpc.Ts for n in w.tune.Np], rel=1e-12)
    assert r.tune.ensemble_scenario == "step_50pct"
    assert r.tune.grid_td_samples * r.mpc.Ts == pytest.approx(max(0.1 * 0.046, 0.1 * r.mpc.Ts))


def test_explicit_ranges_keep_their_meaning(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[tune]\nr_torque = [0.1, 30.0]\nensemble_scenario = "step_15lb"\n', encoding="utf-8")
    assert tune_keys_given(cfg) == {"r_torque", "ensemble_scenario"}
    r = resolved(RIG, 0.05, 0.05, cfg)
    assert r.tune.r_torque == (0.1, 30.0)  # absolute, per (100 N·m)², as written
    assert r.tune.ensemble_scenario == "step_15lb"
    assert r.tune.q_theta == pytest.approx((0.01 * r.mpc.q_theta, 10 * r.mpc.q_theta))  # not given: scaled
    lines = "\n".join(space_lines(RIG, r, tune_keys_given(cfg)))
    assert "`r_torque` = [0.1, 30]: set in the config (absolute)" in lines
    assert "× the default q_theta" in lines


def test_a_plant_without_a_time_scale_needs_explicit_ranges() -> None:
    free = RollModel(J=1.0, K=0.0, B=0.0, Td=0.0)  # a pure inertia without delay: no time scale
    s = Settings()
    with pytest.raises(ConfigError, match=r"^tune: the \[tune\] ranges .* set Np, q_theta"):
        plant_tune(free, s)
    assert plant_tune(free, s, PLANT_KEYS) is s  # every key given: nothing to resolve


@pytest.mark.slow
def test_a_short_study_on_the_rig_searches_stable_designs(tmp_path: Path) -> None:
    cfg = tmp_path / "rig.toml"
    cfg.write_text('[tune]\nscenarios = ["step_50pct"]\nensemble_samples = 8\ngrid_points = 2\n', encoding="utf-8")
    s = resolved(RIG, 0.05, 0.05, cfg)
    records = run_study(f"sqlite:///{tmp_path / 's.db'}", "rig", RIG, s, n_trials=4)
    assert len(records) == 4
    space = {p.name: p for p in search_space(s.tune)}
    for t in records:
        assert t.attrs["grid_unstable"] == 0, t
        assert t.attrs["grid_worst_radius"] < 1.0, t
        assert math.isfinite(t.attrs["settle_s"]["step_50pct"]), t  # a 50 % τmax step, settled
        for name, v in t.params.items():
            if name in space and not t.is_default:
                assert space[name].low <= float(v) <= space[name].high, (name, v)
    assert any(float(t.params["r_torque"]) > 1e6 for t in records)  # the rig's scale, not the wing's [0.1, 30]


@pytest.mark.slow
def test_cli_tunes_the_rig_in_its_own_scale(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "rig.toml"
    model.write_text("[model]\nJ = 0.02\nK = 0.09\nB = 0.006\nTd = 0.046\n", encoding="utf-8")
    rig_config = (Path(__file__).parent / "data" / "rig" / "rig_config.toml").read_text(encoding="utf-8")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        # Ts at T/10: the scale of the search space is tested, not the very quiet rule's T/40 (4× the steps)
        rig_config
        + "\n[mpc]\nTs = 0.05\n"
        + '\n[tune]\nscenarios = ["step_50pct"]\nensemble_samples = 8\ngrid_points = 2\nNp = [10, 40]\n',
        encoding="utf-8",
    )
    out = tmp_path / "tune"
    argv = ["tune", "--model", str(model), "--config", str(cfg), "--storage", f"sqlite:///{tmp_path / 's.db'}"]
    code, _, err = run_cli([*argv, "--trials", "3", "--out", str(out), "--check-samples", "8"], capsys)
    assert code == 0, err
    md = (out / "tune.md").read_text(encoding="utf-8")
    assert "`Np` = [10, 40]: set in the config (absolute)" in md
    assert "`r_torque` = [2.56e+07, 7.68e+09]: [0.1, 30] × the default r_torque 2.56e+08" in md
    assert "`step_50pct`" in md  # the ensemble's scenario: the rig's reference step, not step_15lb
    assert "step_15lb" not in md
    trials = read_trials(f"sqlite:///{tmp_path / 's.db'}", "cwstab-tune")
    assert all(t.attrs["grid_unstable"] == 0 for t in trials)
