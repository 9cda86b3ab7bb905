"""The layout holds: no import loop between floors, thin CLI commands, every registry matched by its implementations."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

import cwstab
from cwstab.artifacts.metrics_csv import COUNT_COLUMNS, HEADER, MetricsRecord
from cwstab.compare.table import metrics_table
from cwstab.config import MPCSettings, ObserverSettings, Settings, SimSettings
from cwstab.controllers.registry import CONTROLLER_NAMES, CONTROLLERS, QP_SOLVERS, controller_order
from cwstab.errors import ConfigError
from cwstab.estimators.gains import OBSERVER_DESIGNS
from cwstab.estimators.registry import STRUCTURE_NAMES, STRUCTURES, structure, structure_of
from cwstab.metrics import METRIC_COLUMNS, Metrics
from cwstab.model import RollModel
from cwstab.plotting import style
from cwstab.registry import (
    DISTURBANCE_MODELS,
    EXPORT_TARGETS,
    OBSERVERS,
    PLANTS,
    QP_BACKENDS,
    SCENARIO_KINDS,
    Choice,
    names,
)
from cwstab.simulate.closed_loop import make_plant
from cwstab.simulate.scenarios import KINDS
from cwstab.steps.design import TARGET_BUILDS

ROOT = Path(cwstab.__file__).parent


@functools.cache
def _nodes(path: Path) -> tuple[ast.AST, ...]:
    """Every node of ``path``'s syntax tree, parsed once per test process: the checks below walk the same 355 files
    of cwstab, tests and bench over and over (each parse of them all took 2 s of CPU; read only, never changed)."""
    return tuple(ast.walk(ast.parse(path.read_text(encoding="utf-8"))))


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every cwstab module ``path`` imports, at module level or inside functions (TYPE_CHECKING included)."""
    out: set[str] = set()
    for node in _nodes(path):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("cwstab")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cwstab"):
            for a in node.names:  # ``from cwstab.pkg import submodule`` imports the submodule
                sub = ROOT.parent.joinpath(*f"{node.module}.{a.name}".split("."))
                is_mod = sub.with_suffix(".py").is_file() or (sub / "__init__.py").is_file()
                out.add(f"{node.module}.{a.name}" if is_mod else node.module)
    return out


def _graph(level: int | None) -> dict[str, set[str]]:
    """Import graph between modules (``level=None``) or between their first ``level`` name parts."""

    def key(mod: str) -> str:
        return mod if level is None else ".".join(mod.split(".")[: level + 1])

    g: dict[str, set[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        src = key(_module_name(path))
        g.setdefault(src, set())
        g[src] |= {key(m) for m in _imports(path) if key(m) != src}
    return g


def _cycle(g: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(g.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(g):
        if n not in state and (c := visit(n)):
            return c
    return None


@pytest.mark.parametrize("level", [1, None], ids=["floors", "modules"])
def test_no_import_loop(level: int | None) -> None:
    """cwstab.X (a floor: a package or top-level module) never imports a floor that imports it back; nor modules."""
    g = _graph(level)
    assert len(g) > (20 if level == 1 else 80)
    assert _cycle(g) is None, f"import loop: {' -> '.join(_cycle(g) or [])}"


FLOORS = {
    **dict.fromkeys(("cwstab", "errors", "units", "validate", "registry"), 0),
    **dict.fromkeys(("config", "fileio", "outpath", "staging", "procs"), 1),
    **dict.fromkeys(("model", "realisation", "safety", "logs", "ulog", "ranges", "sensors"), 2),
    **dict.fromkeys(("estimators", "identify", "simlog"), 3),
    "design": 4,
    "controllers": 5,
    **dict.fromkeys(("simulate", "metrics", "metrics_batch", "torque_study", "limit"), 6),
    **dict.fromkeys(("artifacts", "plotting", "export"), 7),
    **dict.fromkeys(("compare", "sweep", "tune", "verify"), 8),
    "report": 9,
    "steps": 10,
    "cli": 11,
    "api": 12,
}
"""The floors of docs/architecture.md (a new top-level module or package gets its floor here and there)."""


def _floor(mod: str) -> int:
    name = mod.split(".")[1] if "." in mod else "cwstab"
    assert name in FLOORS, f"{mod}: not on a floor; add it to FLOORS here and to docs/architecture.md"
    return FLOORS[name]


def test_floors_only_import_downwards() -> None:
    """Every import goes to the same floor or below; nothing imports the CLI, only the CLI and the front door
    (``cwstab.api``, which the package root reaches by name only, when first used) import the steps."""
    g = _graph(1)
    up = [(s, d) for s, ds in g.items() for d in ds if _floor(d) > _floor(s)]
    assert not up, f"imports up a floor: {up}"
    for src, dst in g.items():
        if src != "cwstab.cli":
            assert "cwstab.cli" not in dst, src
        if src not in ("cwstab.cli", "cwstab.steps", "cwstab.api"):
            assert "cwstab.steps" not in dst, src
        if src.startswith(("cwstab.artifacts", "cwstab.compare")):
            assert "cwstab.report" not in dst, src
    assert "cwstab.compare" not in g["cwstab.artifacts"]
    assert "cwstab.report" not in g["cwstab.artifacts"]


EXPORT_MAY_IMPORT = frozenset(
    {"design", "artifacts", "export", "estimators"} | {n for n, f in FLOORS.items() if f <= 2}
)
"""export/ generates code from a design and nothing else: design/, artifacts/, the base floors 0-2 and the
estimator families (below design/), whose C part lives beside them (``estimators/imu/c.py``) and is asked for."""


def test_export_generates_code_only_verify_runs_it() -> None:
    """export/ never imports simulate/, controllers/ (or verify/); verify/ is the floor above that runs the C."""
    g = _graph(1)
    export = {d.split(".")[1] if "." in d else "cwstab" for d in g["cwstab.export"]}
    assert "design" in export
    assert not export & {"simulate", "controllers", "verify"}, sorted(export)
    assert export <= EXPORT_MAY_IMPORT, sorted(export - EXPORT_MAY_IMPORT)
    assert {"cwstab.export", "cwstab.simulate", "cwstab.controllers"} <= g["cwstab.verify"]
    assert FLOORS["verify"] > max(FLOORS["export"], FLOORS["simulate"], FLOORS["controllers"])


def _command_bodies() -> dict[str, int]:
    """Lines of each ``@app.command`` function body in cwstab/cli (docstring excluded)."""
    out = {}
    for path in sorted((ROOT / "cli").glob("*.py")):
        for node in _nodes(path):
            if isinstance(node, ast.FunctionDef) and any(
                isinstance(d, ast.Call) and getattr(d.func, "attr", "") == "command" for d in node.decorator_list
            ):
                body = node.body[1:] if isinstance(node.body[0], ast.Expr) else node.body
                end = max(getattr(n, "end_lineno", n.lineno) for n in body)
                out[f"{path.stem}.{node.name}"] = end - body[0].lineno + 1
    return out


def test_cli_commands_of_this_layout_are_thin() -> None:
    bodies = _command_bodies()
    for cmd in ("design.design_cmd", "compare.compare_cmd", "report.report_cmd"):
        assert bodies[cmd] <= 20, (cmd, bodies[cmd])


def test_every_registry_has_exactly_its_implementations() -> None:
    assert tuple(OBSERVER_DESIGNS) == names(OBSERVERS)
    assert tuple(QP_SOLVERS) == names(QP_BACKENDS)
    assert names(SCENARIO_KINDS) == KINDS
    assert tuple(TARGET_BUILDS) == names(EXPORT_TARGETS)
    for plant in names(PLANTS):
        s = Settings(sim=SimSettings(plant=plant))
        assert make_plant(RollModel.nominal(), s, 0.1).name == plant
    assert tuple(c.name for c in CONTROLLERS) == CONTROLLER_NAMES
    assert len(set(CONTROLLER_NAMES)) == len(CONTROLLER_NAMES)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: ObserverSettings(method="luenberger2"), "observer.method"),
        (lambda: MPCSettings(qp_backend="osqp-direct"), "mpc.qp_backend"),
        (lambda: SimSettings(plant="wind-tunnel"), "sim.plant"),
    ],
)
def test_config_validation_derives_from_the_registries(make: object, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        make()  # type: ignore[operator]


def test_unregistered_controllers_are_kept_not_dropped() -> None:
    assert controller_order(["zeta", "mpc_constrained", "pid", "zeta"]) == ["pid", "mpc_constrained", "zeta"]
    vals = {c: (0 if c in COUNT_COLUMNS else 0.5) for c in METRIC_COLUMNS}
    recs = [MetricsRecord("step_15lb", "zeta", vals), MetricsRecord("step_15lb", "pid", vals)]
    assert [r[1] for r in metrics_table(recs).rows] == ["pid", "zeta"]
    assert style("zeta") == {"label": "zeta"}
    assert style("pid")["label"] == "PID"


def test_metrics_csv_carries_every_count_of_metrics() -> None:
    """A count (int field) added to Metrics reaches metrics.csv and the table: no second list to edit."""
    ints = {f for f, t in Metrics.__annotations__.items() if t == "int"}
    assert ints
    assert ints == COUNT_COLUMNS
    assert ints <= set(METRIC_COLUMNS)
    assert HEADER[2:] == METRIC_COLUMNS
    assert MetricsRecord("s", "c", {"iae_m_s": 1.5}).iae_m_s == 1.5
    with pytest.raises(AttributeError):
        _ = MetricsRecord("s", "c", {}).iae_m_s


@pytest.mark.parametrize("facade", ["cwstab.config", "cwstab.limit", "cwstab.simulate.batch"])
def test_split_modules_keep_their_import_paths(facade: str) -> None:
    """A module split into parts re-exports every name imported from it anywhere (cwstab, tests, bench)."""
    import importlib

    mod = importlib.import_module(facade)
    exported = set(getattr(mod, "__all__", ()))
    used: set[str] = set()
    for top in (ROOT, ROOT.parent / "tests", ROOT.parent / "bench"):
        for path in sorted(top.rglob("*.py")):
            for node in _nodes(path):
                if isinstance(node, ast.ImportFrom) and node.module == facade:
                    used |= {a.name for a in node.names}
    assert used, facade
    assert used <= exported, f"{facade}: imported but not in __all__: {sorted(used - exported)}"
    assert all(hasattr(mod, name) for name in exported)


NAME_LITERALS_ALLOWED = ("controllers/", "estimators/", "config/")
"""Where a controller's name may be written: its family folder and the registry, the estimators, the config."""


def _name_literals(names: tuple[str, ...]) -> list[str]:
    """``path:line: 'name'`` of every str constant equal to a registered name outside the allowed folders."""
    hits = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(NAME_LITERALS_ALLOWED):
            continue
        for node in _nodes(path):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names:
                hits.append(f"cwstab/{rel}:{node.lineno}: {node.value!r}")
    return hits


def test_no_controller_name_literals_outside_the_families() -> None:
    """The house asks a family's spec (its builders and flags), it never matches a controller's name."""
    assert _name_literals(CONTROLLER_NAMES) == []
    # the walk finds what it looks for: a scenario name is written outside (the front door's default) ...
    assert any(h.startswith("cwstab/api/__init__.py:") for h in _name_literals(("step_15lb",)))
    # ... and the controllers' names are written in their family folders
    mpc = ROOT / "controllers" / "mpc" / "__init__.py"
    found = [n.value for n in _nodes(mpc) if isinstance(n, ast.Constant) and n.value in CONTROLLER_NAMES]
    assert sorted(found) == ["mpc_constrained", "mpc_unconstrained"]


STRUCTURE_LITERALS_ALLOWED = ("registry.py",)
"""Outside the allowed folders, where a wind-torque structure's name may still be written: ``cwstab/registry.py``
(floor 0) writes the names out for the config's validation, which must not import the estimators; a test below
checks they equal the specs'."""


def test_disturbance_models_are_the_registered_structures() -> None:
    """``[observer] disturbance`` validates against exactly the structures of estimators/registry.py."""
    assert tuple(Choice(s.name, s.description) for s in STRUCTURES) == DISTURBANCE_MODELS
    assert names(DISTURBANCE_MODELS) == STRUCTURE_NAMES
    assert len(set(STRUCTURE_NAMES)) == len(STRUCTURE_NAMES)
    assert ObserverSettings().disturbance == STRUCTURES[0].name
    dm = RollModel.nominal().discretize(0.1)
    for s in STRUCTURES:
        aug = s.augment(dm)
        assert aug.n == s.n_states
        assert structure_of(aug) is s
        assert structure(s.name) is s
        assert len(s.states) == s.n_states - 3  # one named wind state per prediction column after the torque
        declared = next(c for c in DISTURBANCE_MODELS if c.name == s.name).params
        assert s.params == tuple(p.name for p in declared)  # its settings are declared with its registry line
        rows = s.horizon(aug, 5)
        assert (rows is None) == (s.n_states == 3)


def test_no_structure_name_literals_outside_the_estimators() -> None:
    """The house asks a structure's spec (``structure_of(aug)``, ``structure(name)``), it never matches its name."""
    hits = [
        h
        for h in _name_literals(STRUCTURE_NAMES)
        if not h.startswith(tuple(f"cwstab/{a}:" for a in STRUCTURE_LITERALS_ALLOWED))
    ]
    assert hits == []
    # the walk finds them where they are written: in their folders (skipped) and in the floor-0 list (allowed)
    assert {h.split(":")[0] for h in _name_literals(STRUCTURE_NAMES)} == {"cwstab/registry.py"}
    for s in STRUCTURES:
        init = ROOT / "estimators" / s.name / "__init__.py"
        found = [n.value for n in _nodes(init) if isinstance(n, ast.Constant)]
        assert s.name in found
