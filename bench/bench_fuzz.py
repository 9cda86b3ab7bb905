"""The fuzz suite's long profile: example count and foreign exceptions (``make fuzz``, ``make bench``).

Runs ``pytest tests/test_fuzz_*.py`` with ``CWSTAB_FUZZ=long`` (every property at its long
budget, together at least 20 000 examples) and ``--runxfail`` (a property marked as pending on
another branch still counts what it finds), then prints, per property and in total, how many
examples ran and how many ended in a foreign exception — an exception or an output that is not
cwstab's own one-line error. Hypothesis stops a property at its first failure and shrinks it, so
one defect shows as a few foreign examples of one type.
"""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    """Run the long profile and print the counts."""
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "outcomes.txt"
        env = {**os.environ, "CWSTAB_FUZZ": "long", "CWSTAB_FUZZ_LOG": str(log)}
        tests = sorted(str(p) for p in (ROOT / "tests").glob("test_fuzz_*.py"))
        t0 = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--runxfail", *tests],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        wall = time.perf_counter() - t0
        lines = log.read_text(encoding="utf-8").splitlines() if log.exists() else []
    ok: collections.Counter[str] = collections.Counter()
    foreign: collections.Counter[tuple[str, str]] = collections.Counter()
    for line in lines:
        parts = line.split()
        if parts[0] == "ok":
            ok[parts[1]] += 1
        else:
            foreign[(parts[1], parts[2])] += 1
    names = sorted(set(ok) | {t for t, _ in foreign})
    print(f"{'property':<22} {'examples':>9} {'foreign':>8}")
    for name in names:
        nf = sum(v for (t, _), v in foreign.items() if t == name)
        print(f"{name:<22} {ok[name] + nf:>9} {nf:>8}")
    total_f = sum(foreign.values())
    print(f"{'total':<22} {sum(ok.values()) + total_f:>9} {total_f:>8}   ({wall:.0f} s wall)")
    for (name, kind), n in sorted(foreign.items()):
        print(f"foreign: {name}: {kind} x{n}")
    summary = [ln for ln in res.stdout.splitlines() if " passed" in ln or " failed" in ln]
    print("pytest:", summary[-1] if summary else res.stdout[-500:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
