"""A time column in the wrong unit is refused, not read as a session 1000 times too long.

A simulator log exported with its time in milliseconds but no unit stated (no units row, a
mapping or preset that says seconds) used to import as a session of 30 000 s for 30 s of
driving: 30 M samples, gigabytes of output and every filter stretched 1000-fold, silently.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from importers import load_session
from replay.errors import SessionError
from tests.importers import writers as W


def test_time_in_milliseconds_without_a_unit_is_refused(tmp_path: Path) -> None:
    cols = W.canonical_columns(duration_s=2.0, rate_hz=500.0)
    cols["t"] = cols["t"] * 1000.0  # 0, 2, 4, ... "seconds": the ms values of a 500 Hz log
    path = W.write_csv(tmp_path / "ms.csv", cols)
    with pytest.raises(SessionError) as err:
        load_session(path)
    msg = str(err.value)
    # names the file and the time column, says how far apart the samples are and what to do
    assert "ms.csv" in msg and "'t'" in msg
    assert "2 s apart" in msg
    assert "milliseconds" in msg and 'unit = "ms"' in msg


def test_time_in_milliseconds_with_its_unit_imports(tmp_path: Path) -> None:
    cols = W.canonical_columns(duration_s=2.0, rate_hz=500.0)
    ref = load_session(W.write_csv(tmp_path / "s.csv", cols), rate_hz=500.0)
    cols["t"] = cols["t"] * 1000.0
    path = W.write_csv(tmp_path / "ms.csv", cols)
    mapping = tmp_path / "ms.toml"
    mapping.write_text(
        'name = "ms"\n[time]\nsource = "t"\nunit = "ms"\n[channels]\n'
        + "".join(
            f'{c} = {{ source = "{c}" }}\n' for c in cols if c.startswith(("chassis_", "cueing_"))
        )
    )
    s = load_session(path, mapping=mapping, rate_hz=500.0)
    # the same clock and samples as the log written in seconds (ms * 1e-3 is exact to 1 ulp)
    np.testing.assert_allclose(s.t, ref.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.column("chassis_ay"), ref.column("chassis_ay"), rtol=1e-12)


def test_a_units_row_in_ms_is_honoured_over_the_preset_default(tmp_path: Path) -> None:
    # the canonical preset says seconds, but a unit stored in the file wins over a preset's
    # default, for the time column as for every channel (README, importers.mapping.apply)
    cols = W.canonical_columns(duration_s=2.0, rate_hz=500.0)
    ref = load_session(W.write_csv(tmp_path / "s.csv", cols), rate_hz=500.0)
    names = list(cols)
    rows = [",".join(names), ",".join("[ms]" if n == "t" else "[]" for n in names)]
    rows += [
        ",".join(repr(float(cols[n][i] * (1000.0 if n == "t" else 1.0))) for n in names)
        for i in range(cols["t"].size)
    ]
    path = tmp_path / "units.csv"
    path.write_text("\n".join(rows) + "\n")
    s = load_session(path, rate_hz=500.0)
    assert s.metadata["time_unit"] == "ms"
    np.testing.assert_allclose(s.t, ref.t, rtol=0, atol=1e-12)  # ms * 1e-3: 1 ulp
    np.testing.assert_allclose(s.column("chassis_ay"), ref.column("chassis_ay"), rtol=1e-12)


def test_a_slow_but_plausible_log_still_imports(tmp_path: Path) -> None:
    # 20 Hz (50 ms steps) is slow for a simulator but a real export rate: not refused
    cols = W.canonical_columns(duration_s=5.0, rate_hz=20.0)
    s = load_session(W.write_csv(tmp_path / "slow.csv", cols), rate_hz=20.0)
    assert s.duration_s == pytest.approx(5.0, abs=1e-12)


def test_inspect_finds_a_dotted_vi_grade_time_column(tmp_path: Path) -> None:
    # VI-grade exports name the time "time.TIME"; inspect looked for it un-normalized, said
    # "no time column found" and showed no rate or duration for any channel
    from importers import inspect_session

    t = np.arange(201) / 100.0
    path = tmp_path / "vi.csv"
    path.write_text(
        "time.TIME;chassis_accelerations.lateral\n" + "".join(f"{x:.2f};{0.1 * x:.3f}\n" for x in t)
    )
    ins = inspect_session(path)
    assert not [n for n in ins.notes if "no time column" in n]
    assert ins.duration_s == pytest.approx(2.0, abs=1e-12)
    # 200 intervals over 2 s
    assert [c.rate_hz for c in ins.channels] == pytest.approx([100.0, 100.0], rel=1e-12)
