"""Build cwstab's sdist and wheel, install the wheel into a fresh venv outside the checkout, run it there.

``python tests/wheel_smoke.py build SRC DIST`` builds ``DIST/cwstab-<v>.tar.gz`` and the wheel built *from that
sdist* (so a file missing from the sdist fails too); ``python tests/wheel_smoke.py check WHEEL`` verifies a
wheel as an installer would (a zip whose every member matches its ``RECORD`` hash and size) and prints one line
``wheel_smoke: error: <wheel>: <what is wrong>`` (exit 2) when it does not. ``tests/test_wheel.py`` drives both,
then installs the wheel with the lock's versions (``uv export --frozen``) into a new venv and runs the
installed ``cwstab`` from a directory outside the checkout.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path


class WheelError(Exception):
    """A wheel an installer would refuse (not a zip, no RECORD, a member whose hash or size is wrong)."""


def check_wheel(wheel: Path) -> list[str]:
    """Verify ``wheel`` against its own ``RECORD``; return the member names.

    Parameters
    ----------
    wheel : Path
        A ``.whl`` file.

    Raises
    ------
    WheelError
        If it is not a readable zip, has no ``*.dist-info/RECORD``, or a member's SHA-256 or size differs
        from the RECORD's.
    """
    try:
        zf = zipfile.ZipFile(wheel)
    except (OSError, zipfile.BadZipFile) as exc:
        raise WheelError(f"{wheel}: not a readable wheel (zip): {exc}") from None
    with zf:
        names = zf.namelist()
        records = [n for n in names if n.endswith(".dist-info/RECORD")]
        if len(records) != 1:
            raise WheelError(f"{wheel}: expected one *.dist-info/RECORD, found {len(records)}")
        try:
            rows = list(csv.reader(io.StringIO(zf.read(records[0]).decode())))
            for row in rows:
                if len(row) != 3 or not row[1]:
                    continue  # RECORD lists itself without a hash
                name, digest, size = row
                data = zf.read(name)
                algo, _, want = digest.partition("=")
                got = base64.urlsafe_b64encode(hashlib.new(algo, data).digest()).rstrip(b"=").decode()
                if got != want or len(data) != int(size):
                    raise WheelError(f"{wheel}: member {name} does not match its RECORD entry (hash or size)")
        except (KeyError, zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
            raise WheelError(f"{wheel}: unreadable member: {exc}") from None
    return names


def build(src: Path, dist: Path) -> tuple[Path, Path]:
    """Build the sdist, then the wheel from it, with the running interpreter (``--no-isolation``: the
    locked setuptools and wheel, no download). Returns ``(sdist, wheel)``."""
    dist.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(src)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]
        raise WheelError(f"{src}: python -m build failed: {tail[0]}")
    sdists, wheels = sorted(dist.glob("cwstab-*.tar.gz")), sorted(dist.glob("cwstab-*.whl"))
    if len(sdists) != 1 or len(wheels) != 1:
        raise WheelError(f"{dist}: expected one sdist and one wheel, found {len(sdists)} and {len(wheels)}")
    return sdists[0], wheels[0]


def copy_tracked(repo: Path, dest: Path) -> Path:
    """The files git tracks in ``repo`` (the working-tree versions) copied to ``dest``: what a clean clone has."""
    proc = subprocess.run(
        ["git", "-C", str(repo), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        capture_output=True,
        check=True,
    )
    for rel in filter(None, proc.stdout.decode().split("\0")):
        src = repo / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def main(argv: list[str]) -> int:
    """The command line (see the module docstring)."""
    try:
        if len(argv) == 3 and argv[0] == "build":
            for p in build(Path(argv[1]), Path(argv[2])):
                print(p)
        elif len(argv) == 2 and argv[0] == "check":
            print(f"{argv[1]}: {len(check_wheel(Path(argv[1])))} members, RECORD verified")
        else:
            print("usage: wheel_smoke.py build SRC DIST | check WHEEL", file=sys.stderr)
            return 2
    except WheelError as exc:
        print(f"wheel_smoke: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
