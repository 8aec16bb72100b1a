"""Integration tests: processes that talk over loopback zenoh (marked ``integration``)."""

import pytest

# The second real stow of the integration tests (a plain-zenoh client following the documented
# order to FINISHED) is slow; the default suite's one real stow is test_wms_service.py's.
# (test_wms_docs.py imports only zenoh, json and the standard library, so it is marked here.)
SLOW_TESTS = {"test_a_plain_zenoh_client_from_the_docs_follows_its_order_to_finished"}


def pytest_collection_modifyitems(items):
    for item in items:
        if "/tests/integration/" in str(item.fspath):
            item.add_marker(pytest.mark.integration)
        if item.name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
