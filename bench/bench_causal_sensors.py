"""The causal limit per sensor set, each Q replayed with noise: does the noisy run settle where the SOCP said?

``python bench/bench_causal_sensors.py [SCENARIO ...]`` (default step_15lb), nominal wing, chatter cap 34 N·m
(1.5× the default MPC's), κ = 3, the named sensor sets of the default config (IMU at 100 Hz, the PX4 gyro).

On the model the internal-model loop ``u = Σ_c q_c ∗ (y_c − P_c u)`` sees ``y_c − P_c u = d_c + n_c`` exactly,
so a noisy run is ``u = clip(Σ_c q_c ∗ (d_c + n_c))`` (the clip to ±τmax as a controller's guard) and
``θ = d + h ∗ u``; each lifted channel gets its own white noise (seeds 0–2), and metrics.py judges the tip.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from cwstab.config import Settings
from cwstab.limit import causal_limit, named_sets
from cwstab.limit.lifting import ExactSampler, channel_samples, responses
from cwstab.metrics import plant_settling, settling_times
from cwstab.model import RollModel
from cwstab.simulate.scenarios import select_scenarios

CAP = 34.0
SEEDS = 3


def main(names: list[str]) -> None:
    settings, model = Settings(), RollModel.nominal()
    Ts, arm, tmax = settings.mpc.Ts, settings.wing.arm_m, settings.wing.tau_max_Nm
    spec = plant_settling(model, settings)
    sigma_tip = np.radians(settings.noise.imu_sigma_deg) * arm
    sampler = ExactSampler(model, settings)
    for sc in select_scenarios(settings, names or ["step_15lb"], model=model):
        n = round(sc.duration_s / Ts) + 1
        t = np.arange(n, dtype=np.float64) * Ts
        d = responses(model, settings, sc, n)
        h = responses(model, settings, None, n)
        best: dict[str, float] = {}
        for s in named_sets(settings):
            t0 = time.time()
            hint = min((best[c] for c in s.contains if c in best), default=None)
            r = causal_limit(model, settings, sc, CAP, channels=s.channels, sensor_set=s.name, hint_s=hint)
            best[s.name] = r.settling_time_s
            if s.channels is None:
                chans = [("imu0.angle", "angle", 0.0, np.radians(settings.noise.imu_sigma_deg))]
            else:
                chans = [(c.name, c.kind, o, c.sigma) for c in s.channels for o in c.offsets(Ts)]
            q = r.q.reshape(len(chans), -1)
            dc = [
                d if (k == "angle" and o == 0.0) else channel_samples(sampler, settings, k, o, sc, n)
                for _, k, o, _ in chans
            ]
            worst = 0.0
            for seed in range(SEEDS):
                rng = np.random.default_rng(seed)
                u = np.zeros(n)
                for qc, dcc, (_, _, _, sig) in zip(q, dc, chans, strict=True):
                    u += np.convolve(qc, dcc + sig * rng.standard_normal(n))[:n]
                u = np.clip(u, -tmax, tmax)
                tip = arm * (d + np.convolve(h, u)[:n])
                times, _ = settling_times(t, tip, sc.edges(), sigma_tip, spec)
                worst = max(worst, max(times))
            print(
                f"{sc.name:<12} {s.name:<28} limit {r.settling_time_s:4.1f} s  noisy replay (seeds 0-{SEEDS - 1}, "
                f"worst) {worst:4.1f} s  chatter {r.chatter_Nm:5.1f} N·m  tip noise {1e3 * r.tip_noise_rms_m:4.2f} mm  "
                f"[{time.time() - t0:.0f} s]",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
