"""Run every ``bench/bench_*.py`` in turn (``make bench``); each prints its own numbers."""

from __future__ import annotations

import runpy
import sys
import traceback
from pathlib import Path


def main() -> int:
    """Run the benchmarks named on the command line, or all of them."""
    here = Path(__file__).parent
    wanted = set(sys.argv[1:])
    failed: list[str] = []
    for path in sorted(here.glob("bench_*.py")):
        if wanted and path.stem.removeprefix("bench_") not in wanted:
            continue
        print(f"== {path.stem} ==", flush=True)
        try:
            runpy.run_path(str(path), run_name="__main__")
        except SystemExit as exc:  # a benchmark that ends with sys.exit must not end the others
            if exc.code not in (0, None):
                failed.append(f"{path.stem} (exit {exc.code})")
        except Exception:  # nor one that crashes: print it, go on, fail at the end
            traceback.print_exc()
            failed.append(f"{path.stem} (crashed)")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
