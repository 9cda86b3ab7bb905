"""Issue 18 item 6: the front door ``import cwstab`` (cwstab/api.py), its doctests and its StateSpace views.

The doctests of cwstab/api.py run here, one test item each (from the repository root, where their
``data/...`` paths are); ``make test`` runs them with the rest of the suite.
"""

from __future__ import annotations

import dataclasses
import doctest
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cwstab
import cwstab.api as api
import cwstab.api.designs as designs
from cwstab.config import ObserverSettings, Settings
from cwstab.errors import ConfigError, CwstabError, ModelError
from cwstab.identify.result import IdentSettings

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
HEAVY = ("cvxpy", "dask", "distributed", "control", "numpy", "scipy", "pandas", "matplotlib", "optuna")

_DOCTESTS = [
    t for m in (api, designs) for t in doctest.DocTestFinder().find(m, m.__name__) if t.examples
]  # cwstab/api/__init__.py and cwstab/api/designs.py


def test_every_public_function_has_an_example() -> None:
    with_examples = {t.name.rpartition(".")[2] for t in _DOCTESTS}
    functions = {
        n for n in api.__all__ if callable(getattr(api, n)) and getattr(api, n).__module__.startswith("cwstab.api")
    }
    assert functions - {"Design"} <= with_examples, functions - with_examples
    assert {"closed_loop", "identify", "design", "simulate", "compare"} <= with_examples


@pytest.mark.parametrize("test", _DOCTESTS, ids=[t.name for t in _DOCTESTS])
def test_doctest(test: doctest.DocTest, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    out: list[str] = []
    runner.run(test, out=out.append, clear_globs=True)
    assert runner.failures == 0, "".join(out)
    assert runner.tries == len(test.examples)


SCRIPT = """
import json, sys
import cwstab
before = sorted({m.split(".")[0] for m in sys.modules} | ({"cwstab.api"} & set(sys.modules)))
names = dir(cwstab)
import cwstab.simulate.scenarios   # a verb subpackage imported before the front door was used
print(json.dumps([before, names, cwstab.__version__, callable(cwstab.simulate), "cwstab.api" in sys.modules]))
"""


def test_import_cwstab_imports_no_heavy_library() -> None:
    """A fresh ``import cwstab`` imports no cvxpy/dask/control (nor numpy & co.) and not the front door."""
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    before, names, version, verb_callable, api_loaded = json.loads(res.stdout.strip().splitlines()[-1])
    assert "cwstab" in before  # the probe sees the imports
    heavy = sorted({*HEAVY, "cwstab.api"} & set(before))
    assert not heavy, f"imported by `import cwstab`: {heavy}"
    assert {"identify", "design", "simulate", "compare", "Design", "IdentifiedModel"} <= set(names)
    assert version == cwstab.__version__
    assert verb_callable  # callable although imported directly, before any front-door name was used
    assert not api_loaded  # ... and the front door itself is still not imported


def test_lazy_names_are_the_api_and_unknown_names_fail() -> None:
    assert set(cwstab.__all__) == {"__version__", *api.__all__, "identify", "design", "simulate", "compare"}
    for name in api.__all__:
        if name not in ("identify", "design", "simulate", "compare"):  # those are the callable subpackages
            assert getattr(cwstab, name) is getattr(api, name)
    assert cwstab.IdentifiedModel is api.IdentResult
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = cwstab.no_such_name


def test_verbs_are_callable_and_still_the_subpackages() -> None:
    """``cwstab.design(...)`` is the front door; ``cwstab.design.bundle`` & co. are untouched."""
    import cwstab.compare.outputs as outputs
    import cwstab.design.bundle as bundle

    assert cwstab.design.bundle is bundle
    assert cwstab.compare.outputs is outputs
    for verb in ("identify", "design", "simulate", "compare"):
        mod = getattr(cwstab, verb)
        assert callable(mod)
        assert mod.__name__ == f"cwstab.{verb}"
        assert sys.modules[f"cwstab.{verb}"] is mod
    d = cwstab.design()
    assert isinstance(d, api.Design)
    assert isinstance(d.bundle, bundle.EstimationMPCDesign)
    assert d.bundle.fingerprint() == api.design().bundle.fingerprint()


def _eig(z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, z.real, -np.abs(z)))]


@pytest.mark.parametrize("disturbance", ["constant", "ramp"])
def test_closed_loop_eigenvalues_are_the_reviews(disturbance: str) -> None:
    """``Design.closed_loop()``'s poles are the review's loop eigenvalues (the exact-zero cluster aside)."""
    s = Settings(observer=dataclasses.replace(ObserverSettings(), disturbance=disturbance))
    if disturbance == "ramp":
        s = Settings(observer=dataclasses.replace(s.observer, poles=(0.65, 0.7, 0.75, 0.8)))
    d = api.design(api.RollModel(J=6000.0, K=24000.0, B=2800.0, Td=0.95), s)
    sys_ = d.closed_loop()
    assert sys_.input_labels == ["tau_w"]
    assert sys_.output_labels == ["theta", "tau_m"]
    assert sys_.dt == pytest.approx(d.Ts)
    rev = _eig(d.review.loop_eigenvalues)
    poles = _eig(sys_.poles())
    assert poles.shape == rev.shape == (d.bundle.dm.n_buffer + 3 + d.bundle.aug.n,)
    nz = rev.size - d.review.loop_zero_eigenvalues
    assert d.review.loop_zero_eigenvalues > 0
    assert nz > 3
    np.testing.assert_allclose(poles[:nz], rev[:nz], rtol=1e-9, atol=1e-12)
    assert np.abs(poles[nz:]).max() < 0.1  # the Jordan block at 0, scattered by rounding as in the review
    assert float(np.abs(poles).max()) == pytest.approx(d.review.spectral_radius, rel=1e-12)
    # the named views compose back into the same loop: feedback of plant and controller
    p, c = d.plant(), d.controller()
    assert (p.input_labels, p.output_labels, c.input_labels, c.output_labels) == (
        ["tau_m"],
        ["theta"],
        ["theta"],
        ["tau_m"],
    )
    lg = d.loop_gain()
    assert lg.nstates == p.nstates + c.nstates


@pytest.mark.slow
def test_identified_model_designs_as_its_model_toml(tmp_path: Path) -> None:
    """``design(identify(...))`` in memory equals ``design(model.toml)`` of the same identification."""
    toml = tmp_path / "model.toml"
    ident = cwstab.identify([DATA / "weight_test.csv", DATA / "motor_steps.csv"], out=toml)
    assert isinstance(ident, cwstab.IdentifiedModel)
    assert toml.is_file()
    a, b = api.design(ident), api.design(toml)
    assert a.bundle.fingerprint() == b.bundle.fingerprint()
    assert a.content_hash != b.content_hash  # the source (in memory vs the file and its hash) is recorded
    assert str(toml) in b.source
    assert a.source.startswith("identified model")
    out = tmp_path / "design"
    c = api.design(toml, out=out)
    assert c.bundle.fingerprint() == b.bundle.fingerprint()
    assert c.content_hash == b.content_hash
    assert (out / "design.json").is_file()
    assert set(c.files) >= {out / "design.json", out / "design.md"}
    assert api.load_design(out).content_hash == c.content_hash


def test_bad_input_is_a_cwstab_error(tmp_path: Path) -> None:
    weights_only = api.identify(DATA / "weight_test.csv")
    assert weights_only.model.Td is None
    with pytest.raises(ModelError, match="no Td"):
        api.design(weights_only)
    assert api.design(weights_only, delay=1.0).model.Td == 1.0
    with pytest.raises(ConfigError, match=r"model\.toml path"):
        api.design(weights_only, delay=1.0, out=tmp_path / "d")
    assert not (tmp_path / "d").exists()
    d = api.design()
    with pytest.raises(ConfigError, match="no_such"):
        api.simulate(d, "no_such_scenario", "pid")
    with pytest.raises(ConfigError, match="nope"):
        api.simulate(d, "step_15lb", "nope")
    result = api.compare(d, ["cosine_gust"], ["pid"], workers=1)
    with pytest.raises(ConfigError, match=r"step_15lb.*cosine_gust"):
        api.compare_figure(result, "step_15lb")
    with pytest.raises(CwstabError, match=r"missing\.csv"):
        api.identify(tmp_path / "missing.csv", settings=IdentSettings())
