"""Shared fixtures: robots are loaded once per session (local files only)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest
from hypothesis import settings

from zdpin.robot import Robot, load_robot

# property and fuzz tests draw the same examples on every run (a red CI is a real, reproducible
# failure); HYPOTHESIS_PROFILE=explore draws new ones each time
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
# an engine="auto" run with numba's cache empty (a fresh CI) would start the background compilation:
# no test leaves a process behind (the tests of that process switch it on for themselves)
os.environ["ZDPIN_BACKGROUND_COMPILE"] = "0"
# the recorder's converted meshes go to a folder of the session's (removed at its end), not the user's cache
if "ZDPIN_CACHE_DIR" not in os.environ:
    os.environ["ZDPIN_CACHE_DIR"] = tempfile.mkdtemp(prefix="zdpin-test-cache-")
    atexit.register(shutil.rmtree, os.environ["ZDPIN_CACHE_DIR"], ignore_errors=True)


@pytest.fixture(scope="session")
def planar5() -> Robot:
    return load_robot("planar5")


@pytest.fixture(scope="session")
def planar3() -> Robot:
    return load_robot("planar3")


@pytest.fixture(scope="session")
def panda() -> Robot:
    return load_robot("panda")


@pytest.fixture(scope="session")
def kinova() -> Robot:
    return load_robot("kinova")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)
