"""replay.config: TOML loading over the defaults, presets, errors naming the key, round trips."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from replay.config import (
    RunConfig,
    config_hash,
    config_to_dict,
    default_config_toml,
    load_config,
)
from replay.errors import ConfigError
from schemes.actual import ActualConfig


def write(tmp_path, text: str):
    path = tmp_path / "cfg.toml"
    path.write_text(text)
    return path


def test_default_toml_loads_to_the_defaults(tmp_path):
    text = default_config_toml()
    cfg = load_config(write(tmp_path, text))
    assert cfg == RunConfig()
    assert config_hash(cfg) == config_hash(RunConfig())
    # every table of RunConfig is in the text, each key with a comment line above it
    doc = tomllib.loads(text)
    assert set(doc) == {f.name for f in dataclasses.fields(RunConfig)}
    assert doc["bladder"]["ceiling_pa"] == 1.5e5
    assert "# [Pa] maximum inner pressure the valves deliver\nceiling_pa = 150000.0" in text


def test_every_parameter_in_config_to_dict():
    d = config_to_dict(RunConfig())
    assert d["actual"]["delay_s"] == 0.0 and d["actual"]["preset"] == "default"
    assert d["trunk"]["k2"] == 3.0e6
    assert d["filters"]["tau_hp"] == 20.99
    assert d["actual_enhanced"]["V"] == 10.0
    assert d["model_feedforward"]["policy"] == "split_splice"
    assert len(d["actual"]) == len(dataclasses.fields(ActualConfig))


def test_preset_selects_delay_and_keys_override_it(tmp_path):
    cfg = load_config(write(tmp_path, '[actual]\npreset = "vi-offline-2018"\n'))
    assert cfg.actual.delay_s == 0.1 and cfg.actual.preset == "vi-offline-2018"
    assert cfg.actual.cutoff_lat_hz == 0.7 and cfg.actual.filter_design_rate_hz == 200.0
    cfg2 = load_config(write(tmp_path, '[actual]\npreset = "vi-offline-2018"\ndelay_s = 0.05\n'))
    assert cfg2.actual.delay_s == 0.05
    assert config_hash(cfg) != config_hash(cfg2) != config_hash(RunConfig())


def test_non_default_round_trip(tmp_path):
    cfg = load_config(
        write(
            tmp_path,
            '[actual]\npreset = "vi-offline-2018"\ntrunk_gain = 1.1\n'
            "[bladder]\nceiling_pa = 1.2e5\n"
            '[model_feedforward]\npolicy = "consistency"\n'
            "[filters]\ntau_lp = 0.05\n"
            '[model_mpc]\nhorizon = 30\nrate_max = 2.0e6\npreview = "log"\n',
        )
    )
    again = load_config(write(tmp_path, default_config_toml(cfg)))
    assert again == cfg
    assert again.bladder.ceiling_pa == 1.2e5 and again.actual.trunk_gain == 1.1
    assert again.model_mpc.horizon == 30 and again.model_mpc.rate_max == 2.0e6
    # an unset optional value is recorded as None (JSON null) in the run's configuration
    assert config_to_dict(RunConfig())["model_mpc"]["rate_max"] is None


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[actual]\ndelay = 0.1\n", r"unknown key \[actual\]\.delay; did you mean 'delay_s'"),
        ("[bladder]\nceiling_pa = -1.0\n", r"\[bladder\]\.ceiling_pa = -1.0 is out of range"),
        ('[trunk]\nm = "heavy"\n', r"\[trunk\]\.m must be a number"),
        ("[actuall]\n", r"unknown table \[actuall\]; did you mean \[actual\]"),
        ('[actual]\npreset = "vi-2019"\n', r"\[actual\]\.preset = 'vi-2019'"),
        ('[model_feedforward]\npolicy = "best"\n', r"policy = 'best' is not one of"),
        ("[filters]\ntau_hp = 0\n", r"\[filters\]\.tau_hp = 0"),
        (
            "[model_mpc]\nhorizn = 10\n",
            r"unknown key \[model_mpc\]\.horizn; did you mean 'horizon'",
        ),
        ("[bladder]\nceiling_pa = 1.0e4\n", r"ceiling_pa = 10000.0 must be > offset_pa"),
        ("[actual]\ncutoff_lat_hz = 120.0\n", r"cutoff_lat_hz = 120.0 must be below half"),
    ],
)
def test_errors_name_the_key(tmp_path, text, needle):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=needle) as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read configuration"):
        load_config(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(write(tmp_path, "[actual\n"))


def test_session_rate_below_100_hz_is_refused_naming_the_key(tmp_path) -> None:
    """A 1 Hz clock would run the stiff trunk model and 10 Hz filters on nonsense."""
    import pytest

    from replay.config import load_config
    from replay.errors import ConfigError

    path = tmp_path / "c.toml"
    path.write_text("[session]\nrate_hz = 1\n")
    with pytest.raises(ConfigError, match=r"\[session\]\.rate_hz = 1\.0 is out of range"):
        load_config(path)
