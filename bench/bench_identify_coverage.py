"""Coverage of the identify intervals under model error (issue 22): do the 95 % intervals of J and K hold the
best linear fit (the fit of the noise-free log) when the plant has dynamics the model lacks?

Simulated rig (J 0.02, K 0.09, B 0.006, Td 46 ms; 200 Hz, 40 s, steps of 0.027 N·m switched on at the first
sample, 1 mrad noise) with Coulomb friction, a sensor pole (a third pole), a ``G sin θ`` restoring term or AR(1)
coloured noise, each at three strengths (:data:`cwstab.identify.truth.STRENGTHS`), 20 seeds each.

Run: ``.venv/bin/python bench/bench_identify_coverage.py [--seeds N]`` (or ``make bench``); prints the table that
``docs/identify.md`` quotes.
"""

from __future__ import annotations

import argparse
import time

from cwstab.identify.truth import STRENGTHS, CoverageCase, coverage


def main() -> None:
    """Print the coverage table."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    n = ap.parse_args().seeds
    print(f"coverage of the 95 % intervals of J and K under model error ({n} seeds per row)")
    print(f"{'model error':<12} {'strength':>8} {'J':>6} {'K':>6} {'width J':>9} {'width K':>9}  covariance")
    tot = hits = 0
    t0 = time.perf_counter()
    for kind, levels in STRENGTHS.items():
        for st in levels:
            r = coverage(CoverageCase(kind, st), range(n))
            h: dict[str, int] = r["hits"]  # type: ignore[assignment]
            w: dict[str, float] = r["width"]  # type: ignore[assignment]
            tot += 2 * n
            hits += h["J"] + h["K"]
            print(
                f"{kind:<12} {st:>8g} {h['J'] / n:>6.0%} {h['K'] / n:>6.0%} {w['J']:>9.2%} {w['K']:>9.2%}  "
                f"{', '.join(r['methods'])}",  # type: ignore[arg-type]
                flush=True,
            )
    print(
        f"all: {hits}/{tot} = {hits / tot:.1%} of the intervals hold the best linear fit (target >= 90 %); "
        f"{time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
