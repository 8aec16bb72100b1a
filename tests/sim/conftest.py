"""Sim tests: every test here builds the robosuite cell (marked ``sim``)."""

import pytest


def pytest_collection_modifyitems(items):
    for item in items:
        if "/tests/sim/" in str(item.fspath):
            item.add_marker(pytest.mark.sim)
