"""An import error tells a user (who has no source tree) what to do next."""

from __future__ import annotations

from pathlib import Path

import pytest

from importers import load_session
from replay.errors import MissingChannelError
from tests.importers import writers as W


def test_no_matching_mapping_says_how_to_give_one(tmp_path: Path) -> None:
    cols = W.canonical_columns()
    del cols["chassis_ay"]
    path = W.write_csv(tmp_path / "s.csv", cols)
    with pytest.raises(MissingChannelError) as err:
        load_session(path)
    msg = str(err.value)
    assert "misses chassis_ay" in msg
    # the way out is a CLI option and the README, not a path into the package's sources
    assert "--mapping FILE.toml" in msg and "README" in msg
    assert "importers/mapping.py" not in msg
