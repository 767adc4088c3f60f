"""load_run gives the run's configuration typed, parsed once; older run folders still read."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from importers.schema import REQUIRED, make_session
from replay.config import RunConfig, config_to_dict
from replay.results import RunResults, load_run, write_run
from schemes.models.parameters import BladderParameters


def _run(tmp_path: Path, info: dict) -> Path:
    t = np.arange(11) / 1000.0
    session = make_session({"t": t, **{c: np.zeros_like(t) for c in REQUIRED}}, {"source": "x"})
    run = RunResults(session=session, models=pa.table({"t": t}), schemes={}, run_info=info)
    return write_run(run, tmp_path / "run")


def test_the_configuration_comes_back_typed(tmp_path):
    cfg = dataclasses.replace(RunConfig(), bladder=BladderParameters(ceiling_pa=1.2e5))
    out = _run(tmp_path, {"config": config_to_dict(cfg)})
    back = load_run(out)
    assert back.config == cfg and back.config_note is None
    assert back.config.bladder.ceiling_pa == 1.2e5


def test_a_run_json_without_or_with_a_foreign_configuration_gives_defaults_and_a_note(tmp_path):
    out = _run(tmp_path, {"schemes": []})
    old = load_run(out)
    assert old.config == RunConfig()
    assert old.config_note == "run.json holds no configuration; defaults shown"
    info = json.loads((out / "run.json").read_text())
    info["config"] = {"bladder": {"ceiling_pa": 1.2e5, "retired_key": 1}}
    (out / "run.json").write_text(json.dumps(info))
    foreign = load_run(out)
    assert foreign.config == RunConfig()
    assert "retired_key" in (foreign.config_note or "")
