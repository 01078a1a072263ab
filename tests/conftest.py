"""Shared pytest fixtures and settings (keep this light: it is imported by every test)."""

import os

import numpy as np
import pytest
from hypothesis import settings

# No per-example deadline: CI machines are shared and timing noise must not fail property
# tests.  HYPOTHESIS_PROFILE=thorough runs more examples.
settings.register_profile("default", deadline=None)
settings.register_profile("thorough", deadline=None, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A numpy Generator with a fixed seed, fresh for each test."""
    return np.random.default_rng(20240611)
