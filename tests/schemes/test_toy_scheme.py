"""Adding a scheme is one module (toy_scheme.py) and one registry line: the rest follows.

The toy's declaration gets a configuration table (TOML in, defaults out), runs in the pipeline
beside the registered schemes, is evaluated on common ground, summarised, measured per turn and
written to the run folder, without any other change.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pyarrow.parquet as pq
import pytest
from scheme_sessions import turns_session
from toy_scheme import TOY_HALF, ToyHalfParams

from replay.config import RunConfig, config_from_mapping, default_config_toml, with_scheme_tables
from replay.errors import ConfigError
from replay.pipeline import run_results
from replay.results import write_run
from schemes.registry import REGISTRY

# the one registry line: REGISTRY with the toy appended
ToyConfig = with_scheme_tables((*REGISTRY, TOY_HALF))(RunConfig)


def test_the_toy_gets_its_configuration_table():
    cfg = config_from_mapping({"toy_half": {"gain": 0.25}}, "toy.toml", ToyConfig)
    assert cfg.scheme_params("toy_half") == ToyHalfParams(gain=0.25)
    with pytest.raises(ConfigError, match=r"toy\.toml: .*\[toy_half\]\.gian.*'gain'"):
        config_from_mapping({"toy_half": {"gian": 0.25}}, "toy.toml", ToyConfig)
    with pytest.raises(ConfigError, match=r"\[toy_half\]\.gain = 2\.0 is out of range"):
        config_from_mapping({"toy_half": {"gain": 2.0}}, "toy.toml", ToyConfig)
    text = default_config_toml(ToyConfig())
    assert "[toy_half]" in text and "fraction of the straight policy" in text
    assert config_from_mapping(tomllib.loads(text), "defaults", ToyConfig) == ToyConfig()
    # the registered configuration does not know it
    with pytest.raises(ConfigError, match="unknown table"):
        config_from_mapping({"toy_half": {"gain": 0.25}})


def test_the_toy_runs_in_the_pipeline_beside_the_registered_schemes(tmp_path):
    session = turns_session(6.0)
    cfg = config_from_mapping({"toy_half": {"gain": 0.25}}, "toy.toml", ToyConfig)
    res = run_results(session, cfg, ["model_feedforward_straight", "toy_half"], threads=1)
    assert list(res.schemes) == ["model_feedforward_straight", "toy_half"]
    toy = res.schemes["toy_half"]
    straight = res.schemes["model_feedforward_straight"]
    # p0 = gain (p'_ch - p'_cu), a quarter of the straight policy's (3.12)
    p_ch = res.models.column("chassis_p_lat").to_numpy()
    p_cu = res.models.column("cueing_p_lat").to_numpy()
    np.testing.assert_array_equal(toy.column("p0").to_numpy(), 0.25 * (p_ch - p_cu))
    np.testing.assert_allclose(
        toy.column("p0").to_numpy(), 0.25 * straight.column("p0").to_numpy(), rtol=1e-12
    )
    assert toy.column_names[-1] == "p0_double"
    # the pipeline saturated and evaluated it: bladder pressures within the ceiling
    ceiling = cfg.bladder.ceiling_pa
    assert toy.column("pc_trunk_left").to_numpy().max() <= ceiling
    assert np.all(np.isfinite(toy.column("y_perceived").to_numpy()))
    # summarised, measured per turn, written like every scheme
    assert "toy_half" in res.run_info["summary"]
    assert "toy_half" in set(res.turns.column("scheme").to_pylist())
    out = write_run(res, tmp_path / "run")
    assert pq.read_table(out / "schemes" / "toy_half.parquet").equals(toy)


def test_every_scheme_parameter_is_enumerable_from_the_declarations():
    from schemes.registry import SCHEME_IDS, parameters

    params = parameters()
    assert {p.scheme for p in params} == set(SCHEME_IDS)
    by_key = {(p.scheme, p.table, p.name): p for p in params}
    v = by_key[("actual_enhanced", "actual_enhanced", "V")]
    assert (v.default, v.unit, v.bounds) == (10.0, "1", {"ge": 0})
    # a shared stage's table is listed under every scheme that reads it
    assert ("actual_enhanced", "actual", "cutoff_lat_hz") in by_key
    assert ("actual", "actual", "cutoff_lat_hz") in by_key
    horizon = by_key[("model_mpc", "model_mpc", "horizon")]
    assert horizon.type is int and horizon.bounds == {"ge": 1, "le": 2000}
    # the defaults are those of the configuration
    from replay.config import RunConfig

    cfg = RunConfig()
    for p in params:
        assert getattr(getattr(cfg, p.table), p.name) == p.default
