"""``cwstab fetch-daqp``: the CLI command `make daqp` runs (no argparse entry point of its own in make)."""

from __future__ import annotations

import hashlib
import shutil
import socket
import tarfile
from pathlib import Path

import pytest

from cwstab.cli import main
from cwstab.errors import ExportError
from cwstab.export import c_build, daqp_sources


def test_an_existing_unpack_is_kept_and_named(
    daqp_src: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dest = tmp_path / "daqp"
    shutil.copytree(daqp_src, dest / "csrc")
    before = sorted(p.relative_to(dest) for p in dest.rglob("*"))
    with pytest.raises(SystemExit) as info:
        main(["fetch-daqp", str(dest)])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == str(dest / "csrc")
    assert sorted(p.relative_to(dest) for p in dest.rglob("*")) == before


def test_make_fetches_through_the_cli() -> None:
    mk = (Path(__file__).parents[1] / "mk" / "daqp.mk").read_text()
    assert "cwstab fetch-daqp $(DAQP_SRC)" in mk
    assert "python -m cwstab" not in mk


def _sdist(tmp_path: Path, *, with_api: bool = True) -> Path:
    """A tarball laid out like DAQP's sdist (``daqp-<version>/csrc/{include,src}``), built here."""
    root = tmp_path / "src" / f"daqp-{c_build.DAQP_VERSION}" / "csrc"
    (root / "src").mkdir(parents=True)
    (root / "src" / "api.c").write_text("int daqp_x(void) { return 1; }\n")
    (root / "include").mkdir()
    if with_api:
        (root / "include" / "api.h").write_text("int daqp_x(void);\n")
    tarball = tmp_path / f"daqp-{c_build.DAQP_VERSION}.tar.gz"
    with tarfile.open(tarball, "w:gz") as tf:
        tf.add(tmp_path / "src" / f"daqp-{c_build.DAQP_VERSION}", arcname=f"daqp-{c_build.DAQP_VERSION}")
    return tarball


def test_the_pinned_url_is_the_pinned_version() -> None:
    assert c_build.DAQP_SDIST_URL.startswith("https://files.pythonhosted.org/packages/")
    assert c_build.DAQP_SDIST_URL.endswith(f"/daqp-{c_build.DAQP_VERSION}.tar.gz")


def test_a_tarball_of_the_pinned_hash_is_unpacked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the pin set to a tarball built here: the real download, check and unpack, without the network
    tarball = _sdist(tmp_path)
    monkeypatch.setattr(daqp_sources, "DAQP_SDIST_SHA256", hashlib.sha256(tarball.read_bytes()).hexdigest())
    dest = tmp_path / "out" / "daqp-src"
    dest.mkdir(parents=True)
    (dest / "stale.txt").write_text("an incomplete earlier unpack\n")
    csrc = c_build.fetch_daqp_sources(dest, url=tarball.as_uri())
    assert csrc == dest / "csrc"
    assert (csrc / "include" / "api.h").read_text() == "int daqp_x(void);\n"
    assert not (dest / "stale.txt").exists()
    assert sorted(p.name for p in dest.parent.iterdir()) == ["daqp-src"]  # no temporary left


def test_a_different_tarball_is_refused_and_nothing_written(tmp_path: Path) -> None:
    tarball = _sdist(tmp_path)
    dest = tmp_path / "out" / "daqp-src"
    with pytest.raises(ExportError, match=r"SHA-256 [0-9a-f]{64}, expected " + c_build.DAQP_SDIST_SHA256) as info:
        c_build.fetch_daqp_sources(dest, url=tarball.as_uri())
    assert "\n" not in str(info.value)
    assert not dest.exists()
    assert not (tmp_path / "out").exists()


def test_no_sources_inside_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    tarball = _sdist(tmp_path, with_api=False)
    monkeypatch.setattr(daqp_sources, "DAQP_SDIST_SHA256", hashlib.sha256(tarball.read_bytes()).hexdigest())
    dest = tmp_path / "out" / "daqp-src"
    with pytest.raises(ExportError, match=r"no csrc/include/api\.h inside"):
        c_build.fetch_daqp_sources(dest, url=tarball.as_uri())
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("where", ["missing-file", "closed-port"])
def test_offline_is_one_line_naming_the_url(tmp_path: Path, where: str) -> None:
    if where == "missing-file":
        url = (tmp_path / "nowhere.tar.gz").as_uri()
    else:
        with socket.socket() as s:  # a port just freed: nothing listens on it
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        url = f"http://127.0.0.1:{port}/daqp-{c_build.DAQP_VERSION}.tar.gz"
    dest = tmp_path / "out" / "daqp-src"
    with pytest.raises(ExportError, match=r"downloading daqp-.*\.tar\.gz from .* failed: .*\(offline\?") as info:
        c_build.fetch_daqp_sources(dest, url=url)
    assert "\n" not in str(info.value)
    assert url in str(info.value)
    assert not (tmp_path / "out").exists()
