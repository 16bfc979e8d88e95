"""Fixtures of the reasoner tests: a stand-in memory of real closed-loop records, and the packaged model.

``data/standin_memory.json`` was written by ``lilo reasoner standin`` (real PDM-Closed evaluations of the
five presets on generated ``train`` scenarios, first frames embedded with the packaged encoder; see
docs/reasoner.md), so every Retrieval here comes from real records. The llama.cpp tests use the packaged
default model; ``make venv`` installs it, and a missing model fails them rather than skipping.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from lilo_reasoner.config import ReasonerConfig
from lilo_reasoner.standin_memory import StandinMemory

DATA = Path(__file__).with_name('data')


@pytest.fixture(scope='session')
def memory_file() -> Path:
    return DATA / 'standin_memory.json'


@pytest.fixture(scope='session')
def memory(memory_file) -> StandinMemory:
    return StandinMemory.load(memory_file)


@pytest.fixture(scope='session')
def query(memory):
    """(description, retrieval) of a stored scene, itself left out of its neighbours."""
    e = memory.experiences[0]
    return e.description, memory.retrieve(e.embedding, k=4, exclude_token=e.scenario_token)


@pytest.fixture(scope='session')
def llama_backend():
    from lilo_reasoner.reasoner import make_backend

    backend = make_backend(ReasonerConfig())
    yield backend
    backend.close()
