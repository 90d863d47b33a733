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


# The xdist groups (README: two test processes, --dist loadgroup) run in one process each, one test after the
# other: the deployed launches (five minutes) and the learning environments (two and a half). Started first,
# each process begins with one of them while the other tests fill both processes around them; left in file
# order, the launches began part-way through and the suite ended on them, one process idle (a clean clone's
# suite: 560 s of tests in file order, 484 s with the groups first). The long runs (marked slow) next, before
# the rest, was slower (540 s, a CPU minute more: the two processes then compiled the same kernels at once).
LONG_GROUPS = ("deploy", "env")


def _group(item) -> str | None:
    mark = item.get_closest_marker("xdist_group")
    return None if mark is None else (mark.args[0] if mark.args else mark.kwargs.get("name"))


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: LONG_GROUPS.index(_group(item)) if _group(item) in LONG_GROUPS
               else len(LONG_GROUPS))
