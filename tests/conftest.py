"""Shared fixtures: the packaged robot config, and deterministic hypothesis settings."""
import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, max_examples=300)
settings.register_profile("dev", deadline=None, max_examples=300)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def robot():
    from hexapod.firmware_py.config import load_robot_config
    return load_robot_config()
