"""uv.lock is what gets installed: it must list exactly pyproject.toml's dependencies, at versions they allow.

``uv sync --locked`` (the Makefile's install) refuses a stale lock too, but only at install time and in uv's
words; this test names the package, offline, on every ``make test``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _declared(pyproject: dict[str, object]) -> dict[tuple[str, str], SpecifierSet]:
    """(name, extra) -> specifier of pyproject's dependencies ('' = runtime)."""
    project = pyproject["project"]
    assert isinstance(project, dict)
    out: dict[tuple[str, str], SpecifierSet] = {}
    groups = {"": project.get("dependencies", []), **project.get("optional-dependencies", {})}
    for extra, reqs in groups.items():
        for text in reqs:
            r = Requirement(text)
            out[(canonicalize_name(r.name), extra)] = r.specifier
    return out


def lock_mismatches(pyproject_text: str, lock_text: str) -> list[str]:
    """Every disagreement between ``pyproject.toml`` and ``uv.lock``, one line each, naming the package."""
    pyproject, lock = tomllib.loads(pyproject_text), tomllib.loads(lock_text)
    packages = lock.get("package", [])
    me = [p for p in packages if p.get("name") == pyproject["project"]["name"]]
    if len(me) != 1:
        return [f"uv.lock: no entry for the project {pyproject['project']['name']!r} (run `make lock`)"]
    locked: dict[tuple[str, str], SpecifierSet] = {}
    for entry in me[0].get("metadata", {}).get("requires-dist", []):
        marker = entry.get("marker", "")
        extra = marker.split("==")[1].strip(" '\"") if marker.startswith("extra ==") else ""
        locked[(canonicalize_name(entry["name"]), extra)] = SpecifierSet(entry.get("specifier", ""))
    versions: dict[str, list[Version]] = {}
    for p in packages:
        if "version" in p:
            versions.setdefault(canonicalize_name(p["name"]), []).append(Version(p["version"]))
    problems = []
    declared = _declared(pyproject)
    for key in sorted(declared.keys() | locked.keys()):
        name, extra = key
        where = f"{name}{f' (extra {extra})' if extra else ''}"
        if key not in locked:
            problems.append(f"{where}: in pyproject.toml but not in uv.lock (run `make lock`)")
        elif key not in declared:
            problems.append(f"{where}: in uv.lock but no longer in pyproject.toml (run `make lock`)")
        elif str(declared[key]) != str(locked[key]):
            problems.append(f"{where}: pyproject.toml asks {declared[key]}, uv.lock was made for {locked[key]}")
        elif not any(declared[key].contains(v, prereleases=True) for v in versions.get(name, [])):
            problems.append(f"{where}: no locked version satisfies {declared[key]}")
    return problems


def test_lock_matches_pyproject() -> None:
    problems = lock_mismatches((ROOT / "pyproject.toml").read_text(), (ROOT / "uv.lock").read_text())
    assert problems == []


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (("numpy>=1.26", "numpy>=1.27"), "numpy: pyproject.toml asks >=1.27, uv.lock was made for >=1.26"),
        (('"pyulog>=1.3",', '"pyulog>=1.3", "allantools>=2019.9",'), "allantools: in pyproject.toml but not in"),
        (('"osqp>=0.6.3",', ""), "osqp: in uv.lock but no longer in pyproject.toml"),
        (("scipy>=1.11", "scipy>=99"), "scipy: pyproject.toml asks >=99"),
    ],
)
def test_lock_mismatch_names_the_package(edit: tuple[str, str], named: str) -> None:
    text = (ROOT / "pyproject.toml").read_text()
    assert edit[0] in text
    problems = lock_mismatches(text.replace(edit[0], edit[1], 1), (ROOT / "uv.lock").read_text())
    assert len(problems) == 1
    assert problems[0].startswith(named)
