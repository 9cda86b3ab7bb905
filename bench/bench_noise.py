"""The gyro noise of the PX4 test logs (docs/identify.md "Sensor noise"): ``.venv/bin/python bench/bench_noise.py``.

For each ``tests/data/px4/*.ulg``: the roll gyro (``sensor_combined.gyro_rad[0]``, the whole log), the rest it
finds, the white σ at the log's rate and averaged over 0.1 s (the 10 Hz control period), the bias and the bias
instability (:func:`cwstab.identify.noise.gyro_noise`), all with their 95 % intervals, in °/s.
"""

from __future__ import annotations

import math
from pathlib import Path

from cwstab.identify.noise import SigmaEstimate, gyro_noise
from cwstab.identify.noise_logs import ulog_gyro


def _ci(e: SigmaEstimate | None) -> str:
    if e is None:
        return "—"
    return f"{math.degrees(e.value):.4f} [{math.degrees(e.low):.4f}, {math.degrees(e.high):.4f}]"


def main() -> None:
    """Print the table."""
    root = Path(__file__).resolve().parents[1] / "tests" / "data" / "px4"
    print("| log | rate, Hz | rest, s | white σ, °/s | σ of 0.1 s means, °/s | bias, °/s | bias instability, °/s (τ) |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted(root.glob("*.ulg")):
        got = ulog_gyro(str(path), None)
        if got is None:
            print(f"| {path.name} | no gyro | | | | | |")
            continue
        w, Ts, _ = got
        g = gyro_noise(w, Ts)
        if g is None:
            continue
        bias = bi = "—"
        if g.bias is not None and g.bias_low is not None and g.bias_high is not None:
            bias = f"{math.degrees(g.bias):.4f} [{math.degrees(g.bias_low):.4f}, {math.degrees(g.bias_high):.4f}]"
        if (
            g.bias_instability is not None
            and g.bias_instability_low is not None
            and g.bias_instability_high is not None
        ):
            bi = (
                f"{math.degrees(g.bias_instability):.4f} [{math.degrees(g.bias_instability_low):.4f}, "
                f"{math.degrees(g.bias_instability_high):.4f}] ({g.bias_instability_tau_s:.3g} s"
                + ("" if g.floor_reached else ", upper bound")
                + ")"
            )
        fd = g.sigma.first_difference
        white = "" if g.sigma.white or fd is None else f" (not white: {math.degrees(fd):.4f} from first differences)"
        cells = [path.name, f"{1 / Ts:.4g}", f"{g.rest_s:.3g}", _ci(g.sigma) + white, _ci(g.sigma_avg), bias, bi]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
