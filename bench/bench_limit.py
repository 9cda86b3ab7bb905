"""The physical limit on the nominal wing (``make bench``): least settle and peak per scenario and reaction
time, the cost of each, and the default MPC's ratio to it."""

from __future__ import annotations

import time

from cwstab.compare.run import run_compare
from cwstab.config import Settings
from cwstab.limit import ratio_text, scenario_limit
from cwstab.model import RollModel
from cwstab.simulate.scenarios import builtin_scenarios

REACTIONS = (0.0, 0.1, 0.5)


def main() -> None:
    """Print the limit table and the default design's ratios."""
    settings = Settings()
    model = RollModel.nominal()
    scen = builtin_scenarios()
    print(f"{'scenario':<18} {'reaction s':>10} {'settle s':>9} {'peak m':>8} {'time s':>7}")
    for name, sc in scen.items():
        for r in REACTIONS:
            t0 = time.perf_counter()
            lim = scenario_limit(model, settings, sc, r)
            dt = time.perf_counter() - t0
            print(f"{name:<18} {r:>10g} {lim.settling_time_s:>9.3g} {lim.peak_tip_m:>8.4g} {dt:>7.2f}")
    res = run_compare(model, settings, controllers=["mpc_unconstrained"], workers=1, limit=True)
    ratios = res.ratios()
    print("default unconstrained MPC against the oracle (reaction 0):")
    for (sc_name, _), (rs, rp) in ratios.items():
        print(f"  {sc_name:<18} settle {ratio_text(rs):>7}   peak {ratio_text(rp):>7}")


if __name__ == "__main__":
    main()
