"""Integration tests: processes that talk over loopback zenoh (marked ``integration``)."""

import pytest


def pytest_collection_modifyitems(items):
    for item in items:
        if "/tests/integration/" in str(item.fspath):
            item.add_marker(pytest.mark.integration)
