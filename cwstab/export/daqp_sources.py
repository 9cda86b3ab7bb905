"""DAQP's C sources: the pinned release, where they are found, and their download (``cwstab fetch-daqp``).

The constrained C controller solves its QP with DAQP, whose C sources come from the pinned ``daqp`` source
distribution on PyPI and are never committed (``make daqp`` runs ``cwstab fetch-daqp build/daqp-src``).
:mod:`cwstab.export.c_build` compiles them; this module only finds and fetches them.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import tarfile
import tempfile
from pathlib import Path

from cwstab.errors import ExportError

DAQP_VERSION = "0.11.0"
"""The DAQP release whose C sources the export is built and tested with (same as the Python package)."""
DAQP_SDIST_SHA256 = "2f27baf18d2acca14186498e651b34e0bed455627e777d3fd8ba655e7e40f920"
DAQP_SDIST_URL = (
    "https://files.pythonhosted.org/packages/c2/5d/6ae925a74c02e68a1356a49261dc42af98fa1cda75c16428e49cb7b1f0f9/"
    f"daqp-{DAQP_VERSION}.tar.gz"
)
"""The sdist's address on PyPI's file host (as PyPI's simple index lists it; the path is a hash of the
file's content, so it names this one file)."""
_DOWNLOAD_TIMEOUT_S = 60.0
"""How long the download may take, s."""
DAQP_ENV = "CWSTAB_DAQP_SRC"
"""Environment variable naming an unpacked DAQP sdist (the directory holding ``csrc/``)."""
DAQP_CORE = ("api.c", "auxiliary.c", "daqp.c", "factorization.c", "utils.c")
"""The DAQP sources the constrained controller is linked with (the rest: ``cwstab_daqp_lean.c``)."""


def daqp_core_sources(csrc: Path) -> list[Path]:
    """DAQP's core sources in ``csrc/src`` (see :data:`DAQP_CORE`); an ExportError if one is missing."""
    srcs = [Path(csrc) / "src" / name for name in DAQP_CORE]
    missing = [p.name for p in srcs if not p.is_file()]
    if missing:
        raise ExportError(f"{csrc}: DAQP sources {', '.join(missing)} missing (daqp=={DAQP_VERSION} expected)")
    return srcs


def _csrc(root: Path) -> Path | None:
    for cand in (root, root / "csrc"):
        if (cand / "include" / "api.h").is_file() and any((cand / "src").glob("*.c")):
            return cand
    return None


def find_daqp_sources(explicit: Path | None = None) -> Path | None:
    """DAQP's ``csrc`` directory: ``explicit`` only if given, else ``$CWSTAB_DAQP_SRC``, else ``build/daqp-src``.

    ``build/daqp-src`` is looked for under the working directory, then under the source tree.
    """
    if explicit is not None:
        return _csrc(Path(explicit))
    cands: list[Path] = []
    if os.environ.get(DAQP_ENV):
        cands.append(Path(os.environ[DAQP_ENV]))
    cands.append(Path.cwd() / "build" / "daqp-src")
    cands.append(Path(__file__).resolve().parents[2] / "build" / "daqp-src")
    for c in cands:
        found = _csrc(c)
        if found is not None:
            return found
    return None


def require_daqp_sources(explicit: Path | None = None) -> Path:
    """Like :func:`find_daqp_sources` but an :class:`ExportError` naming the fix when absent."""
    found = find_daqp_sources(explicit)
    if found is None:
        where = explicit if explicit is not None else os.environ.get(DAQP_ENV) or "build/daqp-src"
        raise ExportError(
            f"DAQP C sources not found at {where}: run `make daqp` (fetches daqp=={DAQP_VERSION} from PyPI) "
            f"or set {DAQP_ENV}"
        )
    return found


def fetch_daqp_sources(dest: Path, *, url: str = DAQP_SDIST_URL) -> Path:
    """Download the pinned DAQP sdist, check its SHA-256 and unpack it to ``dest`` (atomically).

    The tarball is read straight from ``url`` (PyPI's file host by default: the release's own address),
    with no pip run: ``pip download --no-binary`` built the sdist's metadata in an isolated
    environment first (about 6.5 s CPU, 10 s wall, for the same 86 kB file).

    Parameters
    ----------
    dest : Path
        Directory to unpack into; an existing complete unpack is kept (nothing is downloaded).
    url : str
        Where the tarball is read from (``https://``, ``http://`` or ``file://``, e.g. a mirror or
        an offline copy); it must still hash to :data:`DAQP_SDIST_SHA256`.

    Returns
    -------
    Path
        The ``csrc`` directory inside ``dest``.

    Raises
    ------
    ExportError
        One line: the download failed (offline, 404, timeout), the SHA-256 differs, or no DAQP
        sources are inside.
    """
    dest = Path(dest)
    if (found := _csrc(dest)) is not None:
        return found
    import urllib.error  # here, not at import: http/ssl cost every CLI start ~30 ms
    import urllib.request

    name = f"daqp-{DAQP_VERSION}.tar.gz"
    try:
        with urllib.request.urlopen(url, timeout=_DOWNLOAD_TIMEOUT_S) as resp:
            data = resp.read()
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", None) or exc
        raise ExportError(f"downloading {name} from {url} failed: {reason} (offline? see docs/export.md)") from None
    digest = hashlib.sha256(data).hexdigest()
    if digest != DAQP_SDIST_SHA256:
        raise ExportError(f"{name} from {url}: SHA-256 {digest}, expected {DAQP_SDIST_SHA256}")
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest.parent, prefix=".daqp-dl-") as tmp:
        unpack = Path(tmp) / "unpacked"
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tf:
            tf.extractall(unpack, filter="data")
        root = unpack / f"daqp-{DAQP_VERSION}"
        if _csrc(root) is None:
            raise ExportError(f"{name}: no csrc/include/api.h inside")
        if dest.exists():
            shutil.rmtree(dest)
        root.rename(dest)
    return dest / "csrc"
