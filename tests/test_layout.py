"""The layout lists match the tree: docs/architecture.md's floor table and the README's layout block.

Both name exactly the top-level packages and modules of ``cwstab/`` (a package with its ``/``); the
floor table gives each its floor of ``FLOORS`` (tests/test_architecture.py); every submodule or
folder either list names inside a package exists there.
"""

from __future__ import annotations

import re
from pathlib import Path

from test_architecture import FLOORS

import cwstab

ROOT = Path(cwstab.__file__).parent
REPO = ROOT.parent
NAME = re.compile(r"(?<![\w/.])(\w+\.py|\w+/)(?=\s|$)")
"""A module (``name.py``) or folder (``name/``) in the README's layout block."""


def _tree() -> set[str]:
    """``cwstab/``'s top-level packages (``name/``) and modules (``name``, without ``.py``)."""
    pkgs = {f"{p.name}/" for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    mods = {p.stem for p in ROOT.glob("*.py") if p.name != "__init__.py"}
    return pkgs | mods


def _children(pkg: str) -> set[str]:
    """What package ``pkg`` (``name/``) holds: its modules (``x.py``) and folders (``x/``)."""
    d = ROOT / pkg.rstrip("/")
    dirs = {f"{p.name}/" for p in d.iterdir() if p.is_dir() and p.name != "__pycache__"}
    return {p.name for p in d.glob("*.py")} | dirs


def _floor_table() -> tuple[dict[str, int], dict[str, set[str]]]:
    """docs/architecture.md's floor table: top-level name → floor; package → the submodules named in its ``(…)``."""
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    floors: dict[str, int] = {}
    subs: dict[str, set[str]] = {}
    for m in re.finditer(r"^\| (\d+) \| [^|]+ \| (.+) \|$", text, re.MULTILINE):
        for tok in re.finditer(r"`([\w.]+/?)`(?:\s*\(([^)]*)\))?", m.group(2)):
            name = tok.group(1)
            assert name not in floors, f"docs/architecture.md: {name} on two floors"
            floors[name] = int(m.group(1))
            inner = re.findall(r"`(\w+)`", tok.group(2) or "")
            if inner:
                subs[name] = {f"{s}.py" for s in inner}
    return floors, subs


def _readme_layout() -> tuple[set[str], dict[str, set[str]]]:
    """The README's ``cwstab/`` block: its top-level names and, per package, the modules/folders it names."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    lines = block.splitlines()
    start = lines.index("cwstab/")
    top: set[str] = set()
    subs: dict[str, set[str]] = {}
    pkg: str | None = None
    for line in lines[start + 1 :]:
        if line and not line.startswith(" "):
            break  # the next top-level folder of the repository (data/, docs/, ...)
        names = NAME.findall(line)
        if line.startswith("  ") and not line.startswith("   "):  # a line of its own: a package or modules
            first = line.split()[0]
            if first.endswith("/"):
                pkg, names = first, names[1:]
                top.add(pkg)
                subs.setdefault(pkg, set())
            else:
                pkg = None
                top |= {n.removesuffix(".py") if n.endswith(".py") else n for n in names}
                continue
        if pkg is not None:
            subs[pkg] |= set(names)
    return top, subs


def test_floor_table_names_the_tree_and_floors() -> None:
    floors, subs = _floor_table()
    tree = _tree()
    assert set(floors) == tree, (
        f"only in the table: {sorted(set(floors) - tree)}; only in cwstab/: {sorted(tree - set(floors))}"
    )
    assert {n.rstrip("/"): f for n, f in floors.items()} == {n: f for n, f in FLOORS.items() if n != "cwstab"}
    for pkg, named in subs.items():
        assert named <= _children(pkg), f"docs/architecture.md: {pkg} has no {sorted(named - _children(pkg))}"
    verify = {"ctypes_controller.py", "qp_bound.py", "pil.py", "pil_link.py", "on_target.py", "isolation_view.py"}
    assert subs["verify/"] == verify


def test_readme_layout_names_the_tree() -> None:
    top, subs = _readme_layout()
    tree = _tree()
    assert top == tree, f"only in the README: {sorted(top - tree)}; only in cwstab/: {sorted(tree - top)}"
    for pkg, named in subs.items():
        assert named <= _children(pkg), f"README layout: {pkg} has no {sorted(named - _children(pkg))}"
    assert {"pil.py", "qp_bound.py", "on_target.py", "ctypes_controller.py"} <= subs["verify/"]
    assert not subs["export/"] & subs["verify/"]
