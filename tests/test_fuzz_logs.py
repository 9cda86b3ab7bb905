"""Property: the log loader returns clean data or raises LogError, for any bytes and any column map."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
from fuzz_support import assert_one_line, budget, record
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_cli import log_text

from cwstab.errors import CwstabError
from cwstab.logs import load_log

columns = st.one_of(
    st.none(),
    st.dictionaries(
        st.sampled_from(["roll", "torque", "time", "disturbance", "bogus"]),
        st.sampled_from(["time_s", "roll_rad", "motor_torque_Nm", "roll_deg", "a", ""]),
        max_size=2,
    ),
)


@budget(40, 4000)
@given(data=log_text(), cols=columns, resample=st.booleans())
def test_loader_answers_with_data_or_its_own_error(data: bytes, cols: dict[str, str] | None, resample: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        path.write_bytes(data)
        try:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    log = load_log(path, columns=cols, resample=resample) if cols else load_log(path, resample=resample)
            except CwstabError as exc:
                assert_one_line(exc)
                record("log_loader")
                return
            assert np.all(np.isfinite(log.t))
            assert np.all(np.isfinite(log.theta))
            record("log_loader")
        except BaseException as exc:
            record("log_loader", exc)
            raise
