"""The parameter space of sweeps and tuning: enumeration, grid files, Latin hypercube."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay.config import RunConfig, load_config
from replay.errors import ConfigError
from replay.param_space import (
    apply_point,
    grid_points,
    load_grid,
    parameter_space,
    parse_grid,
    sample_points,
)


def test_space_lists_every_leaf_with_its_declared_range() -> None:
    space = parameter_space()
    gain = space["actual.trunk_gain"]
    assert (gain.kind, gain.default, gain.lower, gain.upper) == ("float", 1.27, 0.0, None)
    assert not gain.lower_open and not gain.bounded
    assert space["haptic.order"].kind == "int"
    assert (space["haptic.order"].lower, space["haptic.order"].upper) == (1.0, 8.0)
    assert space["trunk.K_grav"].bounded
    assert space["actual.preset"].choices == ("default", "vi-offline-2018")
    assert space["bladder.G_bl"].lower_open  # gt=0
    # every table of RunConfig is there
    assert {n.split(".")[0] for n in space} >= {"trunk", "bladder", "actual", "model_mpc", "turns"}


def test_apply_point_goes_through_config_validation() -> None:
    cfg = apply_point(RunConfig(), {"actual.trunk_gain": 2.0, "filters.tau_lp": 0.05})
    assert cfg.actual.trunk_gain == 2.0 and cfg.filters.tau_lp == 0.05
    assert cfg.actual.trunk_exponent == RunConfig().actual.trunk_exponent
    with pytest.raises(ConfigError, match=r"\[actual\]\.trunk_gain = -1.0 is out of range"):
        apply_point(RunConfig(), {"actual.trunk_gain": -1.0}, "g.toml")
    with pytest.raises(
        ConfigError,
        match=r"g.toml: unknown parameter \[actual\]\.trunk_gian; did you mean \[actual\]\.trunk_gain",
    ):
        apply_point(RunConfig(), {"actual.trunk_gian": 1.0}, "g.toml")


def test_apply_point_keeps_a_base_config_from_a_file(tmp_path: Path) -> None:
    base_file = tmp_path / "base.toml"
    base_file.write_text('[actual]\npreset = "vi-offline-2018"\nleg_gain = 0.5\n')
    base = load_config(base_file)
    cfg = apply_point(base, {"actual.trunk_gain": 1.5})
    assert (cfg.actual.delay_s, cfg.actual.leg_gain, cfg.actual.trunk_gain) == (0.1, 0.5, 1.5)


def test_grid_product_and_ranges(tmp_path: Path) -> None:
    path = tmp_path / "grid.toml"
    path.write_text(
        "[actual]\ntrunk_gain = { min = 1.0, max = 2.0, steps = 3 }\n"
        "trunk_exponent = [0.7, 0.9]\n[filters]\ntau_lp = 0.08\n"
        "[haptic]\ncutoff_hz = { min = 1.0, max = 100.0, steps = 3, log = true }\n"
    )
    axes = load_grid(path, RunConfig())
    assert [a.name for a in axes] == [
        "actual.trunk_gain",
        "actual.trunk_exponent",
        "filters.tau_lp",
        "haptic.cutoff_hz",
    ]
    assert axes[0].values == (1.0, 1.5, 2.0)
    np.testing.assert_allclose(axes[3].values, [1.0, 10.0, 100.0], rtol=1e-12)
    points = grid_points(axes)
    assert len(points) == 3 * 2 * 1 * 3
    assert points[0] == {
        "actual.trunk_gain": 1.0,
        "actual.trunk_exponent": 0.7,
        "filters.tau_lp": 0.08,
        "haptic.cutoff_hz": 1.0,
    }
    assert points[-1]["actual.trunk_gain"] == 2.0 and points[-1]["haptic.cutoff_hz"] == 100.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[actual]\ntrunk_gian = [1.0]\n", r"unknown parameter \[actual\]\.trunk_gian"),
        ("[actul]\ntrunk_gain = [1.0]\n", r"unknown parameter \[actul\]\.trunk_gain"),
        ("[actual]\ntrunk_gain = [1.0, -0.5]\n", r"\[actual\]\.trunk_gain = -0.5 is out of range"),
        (
            "[actual]\ntrunk_gain = { min = -1.0, max = 2.0, steps = 3 }\n",
            r"\[actual\]\.trunk_gain = -1.0 is out of range",
        ),
        (
            "[bladder]\nG_bl = { min = 0.0, max = 2e7, steps = 2 }\n",
            r"\[bladder\]\.G_bl = 0.0 is out of range",
        ),
        (
            "[actual]\ntrunk_gain = { min = 2.0, max = 1.0, steps = 3 }\n",
            r"max = 1 must be above min = 2",
        ),
        (
            "[actual]\ntrunk_gain = { min = 1.0, max = 2.0, step = 3 }\n",
            r"unknown range key\(s\) step",
        ),
        (
            "[actual]\ntrunk_gain = { min = 1.0, max = 2.0, steps = 1 }\n",
            r"steps must be an integer >= 2",
        ),
        ("[actual]\ntrunk_gain = []\n", r"gives no value"),
        ('[actual]\npreset = ["x"]\n', r"\[actual\]\.preset = 'x' is not one of"),
        ("[session]\nrate_hz = [500.0]\n", r"\[session\]\.rate_hz cannot vary between points"),
        ("[actual]\ntrunk_gain = ['a']\n", r"\[actual\]\.trunk_gain must be a number"),
        ("trunk_gain = [1.0]\n", r"outside any table"),
        ("", r"names no parameter"),
    ],
)
def test_bad_grids_are_refused_naming_the_key(text: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "grid.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load_grid(path, RunConfig())
    assert str(path) in str(err.value)


def test_a_range_without_steps_needs_samples() -> None:
    axes = parse_grid({"actual": {"trunk_gain": {"min": 1.0, "max": 2.0}}}, RunConfig())
    with pytest.raises(ConfigError, match=r"\[actual\]\.trunk_gain is a range without steps"):
        grid_points(axes)
    assert len(sample_points(axes, 5)) == 5


def test_latin_hypercube_is_seeded_and_stratified() -> None:
    axes = parse_grid(
        {
            "actual": {
                "trunk_gain": {"min": 0.5, "max": 2.5},
                "trunk_exponent": [0.6, 0.7, 0.8, 0.9],
            },
            "haptic": {"cutoff_hz": {"min": 1.0, "max": 100.0, "log": True}},
            "filters": {"tau_lp": 0.1},
        },
        RunConfig(),
    )
    n = 16
    a, b, c = (
        sample_points(axes, n, seed=3),
        sample_points(axes, n, seed=3),
        sample_points(axes, n, seed=4),
    )
    assert a == b and a != c
    gains = np.array([p["actual.trunk_gain"] for p in a])
    # one sample in each of the n equal strata: the defining property of a Latin hypercube
    assert sorted(np.floor((gains - 0.5) / 2.0 * n).astype(int)) == list(range(n))
    cut = np.log10([p["haptic.cutoff_hz"] for p in a])
    assert sorted(np.floor(cut / 2.0 * n).astype(int)) == list(range(n))
    exps = [p["actual.trunk_exponent"] for p in a]
    assert {v: exps.count(v) for v in set(exps)} == {0.6: 4, 0.7: 4, 0.8: 4, 0.9: 4}
    assert all(p["filters.tau_lp"] == 0.1 for p in a)
