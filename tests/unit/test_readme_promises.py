"""Every test the README's promises name exists, so a promise never points at nothing."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_test_named_by_a_promise_exists():
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("Promises, each with the test") : readme.index("### The run report")]
    named = set(re.findall(r"`(test_[a-z0-9_]+)`", section))
    assert len(named) >= 10
    defined = {
        match
        for path in (ROOT / "tests").rglob("test_*.py")
        for match in re.findall(r"^def (test_[a-z0-9_]+)\(", path.read_text(), flags=re.M)
    }
    assert sorted(named - defined) == []
