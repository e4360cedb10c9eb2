"""Shared test fixtures: the real-data folder beside the checkout, and seeded generators."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]
SHARED_FIXTURES = ROOT.parent / "shared" / "fixtures"


@pytest.fixture
def shared_fixtures() -> Path:
    """``../shared/fixtures`` beside the project root; skips the test where it is absent."""
    if not SHARED_FIXTURES.is_dir():
        pytest.skip(f"real-data fixtures not found at {SHARED_FIXTURES} (a fresh clone has no ../shared)")
    return SHARED_FIXTURES


@pytest.fixture
def midair_fixture(shared_fixtures) -> Path:
    path = shared_fixtures / "midair" / "Kite_test" / "cloudy"
    if not (path / "sensor_records.hdf5").is_file():
        pytest.skip(f"Mid-Air fixture missing: {path}")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


@pytest.fixture
def one_torch_thread():
    """One intra-op torch thread for the test: on a shared 2-core machine, OpenMP spinning makes
    2 threads up to 8x slower for tiny models."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


#: A tiny model preset for training tests (64 px input, FlowNetS widths / 8): seconds per epoch.
TINY_PRESET_YAML = """\
name: tiny
image_width_px: 64
image_height_px: 64
channel_multiplier: 0.125
rnn_hidden_size: 16
attention_layers: 1
attention_heads: 2
head_hidden_size: 16
"""


@pytest.fixture(scope="session")
def tiny_preset(tmp_path_factory) -> Path:
    """Path of a YAML file holding :data:`TINY_PRESET_YAML`."""
    path = tmp_path_factory.mktemp("presets") / "tiny.yaml"
    path.write_text(TINY_PRESET_YAML)
    return path
