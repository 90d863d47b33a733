"""Shared fixtures: the paper's runs are simulated once per test session."""

import functools

import pytest

from airground import load_scenario, simulate


@functools.lru_cache(maxsize=None)
def run_builtin(name: str):
    return simulate(load_scenario(name))


@pytest.fixture(scope="session")
def paper3():
    return run_builtin("paper-3")


@pytest.fixture(scope="session")
def paper5():
    return run_builtin("paper-5")


@pytest.fixture(scope="session")
def even50():
    return run_builtin("even-50")
