"""Shared fixtures: robots are loaded once per session (local files only)."""

from __future__ import annotations

import numpy as np
import pytest

from zdpin.robot import Robot, load_robot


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
