"""Property: the CLI entry points answer with success or cwstab's own one-line error, nothing else.

``identify``, ``design`` and ``compare`` are called in-process through :func:`cwstab.cli.main`
with drawn files (logs of arbitrary text and bytes, model and config TOML with extreme values)
and drawn options (numbers as text, unknown flags, ``--out`` on an existing file, directory or an
input). The outcome must be exit 0, or exit 2 with exactly one line ``cwstab: error: ...`` on
stderr: no traceback, no usage box, no warning before the error.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from fuzz_support import any_float, budget, check_cli, finite, toml_literal
from hypothesis import given
from hypothesis import strategies as st

number_text = st.one_of(
    any_float.map(repr),
    st.sampled_from(["", "abc", "1e400", "-0", "0x10", "1_0", " 3", "nan", "-inf", "1e6", "30", "4.99", "0"]),
)
HEADER = "time_s,roll_rad,motor_torque_Nm,disturbance_torque_Nm"
cell = st.one_of(finite.map(lambda v: f"{v:.6g}"), st.sampled_from(["", "nan", "x", ",", '"1"', "1e999"]))


@st.composite
def log_text(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["rows", "commas", "binary", "header"]))
    if kind == "binary":
        return draw(st.binary(max_size=200))
    if kind == "commas":
        return b",,,\n" * draw(st.integers(0, 50))
    header = draw(st.sampled_from([HEADER, "time_s,roll_deg,motor_torque_Nm", "a,b", ""]))
    if kind == "header":
        return (header + "\n").encode()
    n = draw(st.integers(0, 150))
    Ts = draw(st.sampled_from([0.001, 0.01, 0.05]))
    rows = [header]
    for k in range(n):
        if draw(st.integers(0, 20)) == 0:
            rows.append(",".join(draw(st.lists(cell, min_size=1, max_size=5))))
        else:
            rows.append(f"{k * Ts:.6f},{0.01 * (k % 7):.6g},{100.0 * ((k // 10) % 2):.6g},0")
    return ("\n".join(rows) + "\n").encode()


def _write(d: Path, name: str, data: bytes | str) -> Path:
    p = d / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return p


@budget(20, 2500)
@given(
    log=log_text(),
    opts=st.lists(
        st.one_of(
            st.tuples(st.sampled_from(["--delay", "--max-delay", "--id-cutoff", "--bootstrap", "--seed"]), number_text),
            st.tuples(st.just("--columns"), st.sampled_from(["roll=motor_torque_Nm", "roll=nope", "x", "roll=time_s"])),
            st.tuples(st.just("--method"), st.sampled_from(["output-error", "inverse-dynamics", "magic"])),
            st.tuples(st.sampled_from(["--resample", "--coulomb", "--bogus"]), st.just("")),
        ),
        max_size=3,
    ),
    out=st.sampled_from(["new", "dir", "same"]),
)
def test_identify_answers_in_one_line(log: bytes, opts: list[tuple[str, str]], out: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        path = _write(d, "log.csv", log)
        target = {"new": d / "model.toml", "dir": d, "same": path}[out]
        argv = ["identify", str(path), "--out", str(target), "--bootstrap", "0"]
        for k, v in opts:
            argv += [k] if v == "" else [k, v]
        check_cli("cli_identify", argv)


config_text = st.one_of(
    st.just(""),
    st.builds(
        lambda sec, key, v: f"[{sec}]\n{key} = {toml_literal(v)}\n",
        st.sampled_from(["wing", "mpc", "pid", "observer", "noise", "safety", "sim", "wind"]),
        st.sampled_from(
            [
                "tau_max_Nm",
                "span_m",
                "Ts",
                "Np",
                "q_theta",
                "r_torque",
                "Kp",
                "R",
                "imu_sigma_deg",
                "theta_bound_rad",
                "substeps",
                "ref_speed_kmh",
                "poles",
                "slack_penalty",
            ]
        ),
        st.one_of(finite, any_float, st.integers(-5, 10**6), st.sampled_from(["x", True])),
    ),
    st.binary(max_size=40).map(lambda b: b.decode("latin-1")),
)


def _model_text(vals: dict[str, Any]) -> str:
    return "[model]\n" + "".join(f"{k} = {toml_literal(v)}\n" for k, v in vals.items())


model_vals = st.fixed_dictionaries(
    {"J": st.one_of(st.just(6374.5), finite), "K": st.one_of(st.just(25489.0), finite), "B": st.just(3000.0)},
    optional={"Td": st.one_of(st.just(1.0), finite)},
)
SHORT = "[scenarios.tiny]\nkind = 'weight_steps'\nduration_s = 2.0\ntimes_s = [0.5]\nweights_lb = [15.0]\n"


@budget(15, 1500)
@given(
    cfg=config_text,
    model=st.one_of(st.none(), model_vals),
    delay=st.one_of(st.none(), number_text),
    out=st.sampled_from(["new", "file", "model"]),
    extra=st.sampled_from([[], ["--double"], ["--target", "z80"], ["--bogus"]]),
)
def test_design_answers_in_one_line(
    cfg: str, model: dict[str, Any] | None, delay: str | None, out: str, extra: list[str]
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cpath = _write(d, "c.toml", cfg)
        mpath = _write(d, "m.toml", _model_text(model)) if model is not None else None
        target = {"new": d / "out", "file": cpath, "model": mpath or cpath}[out]
        argv = ["design", "--out", str(target), "--config", str(cpath), *extra]
        if mpath is not None:
            argv.insert(1, str(mpath))
        if delay is not None:
            argv += ["--delay", delay]
        check_cli("cli_design", argv)


@budget(15, 1500)
@given(
    cfg=config_text,
    model=st.one_of(st.none(), model_vals),
    delay=st.one_of(st.none(), number_text),
    controller=st.sampled_from(["pid", "mpc_unconstrained", "nope"]),
    out=st.sampled_from(["none", "new", "file"]),
    plant=st.sampled_from([[], ["--plant", "motors"], ["--plant", "x"]]),
)
def test_compare_answers_in_one_line(
    cfg: str, model: dict[str, Any] | None, delay: str | None, controller: str, out: str, plant: list[str]
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        text = cfg if cfg.startswith("[") else ""
        cpath = _write(d, "c.toml", SHORT + text if text else SHORT + cfg)
        argv = ["compare", "--config", str(cpath), "--scenario", "tiny", "--controller", controller, *plant]
        if model is not None:
            argv += ["--model", str(_write(d, "m.toml", _model_text(model)))]
        if delay is not None:
            argv += ["--delay", delay]
        if out != "none":
            argv += ["--out", str(d / "out" if out == "new" else cpath)]
        check_cli("cli_compare", argv)
