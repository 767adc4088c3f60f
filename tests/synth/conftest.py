from __future__ import annotations

import pytest

from importers.synth import SynthSession, synthesize


@pytest.fixture(scope="session")
def opening() -> SynthSession:
    return synthesize("opening", seed=0)


@pytest.fixture(scope="session")
def lap() -> SynthSession:
    return synthesize("lap", seed=0)
