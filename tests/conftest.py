"""Shared fixtures: the paper's runs are simulated once per test session. And the order of the tests: the
long xdist groups first."""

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


# The order of the tests, longest first (as a scheduler packs jobs onto machines): the xdist groups, which run
# in one process each, one test after the other (README: two test processes, --dist loadgroup): the
# deployed launches (five minutes) and the learning environments (two and a half); then the long runs
# (marked slow); then the rest, in file order. Each of the two processes begins with a group while the
# other tests fill both around them. In file order the launches began part-way through and the suite ended
# on them with one process idle: a clean clone's suite took 560 s of tests, and 484 s with the groups first.
LONG_GROUPS = ("deploy", "env")


def _rank(item) -> int:
    mark = item.get_closest_marker("xdist_group")
    group = None if mark is None else (mark.args[0] if mark.args else mark.kwargs.get("name"))
    if group in LONG_GROUPS:
        return LONG_GROUPS.index(group)
    return len(LONG_GROUPS) + (item.get_closest_marker("slow") is None)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_rank)
