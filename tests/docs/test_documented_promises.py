"""Every test the documented promises name exists, so a promise never points at nothing."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROMISES = ROOT / "docs" / "outputs.md"
HEADING = "## Promises, each with the test that holds it"


def test_every_test_named_by_a_promise_exists():
    text = PROMISES.read_text()
    assert HEADING in text, f"{PROMISES.relative_to(ROOT)} has no section {HEADING!r}"
    section = text.split(HEADING, 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`(test_[a-z0-9_]+)`", section))
    assert len(named) >= 10
    defined = {
        match
        for path in (ROOT / "tests").rglob("test_*.py")
        for match in re.findall(r"^def (test_[a-z0-9_]+)\(", path.read_text(), flags=re.M)
    }
    assert sorted(named - defined) == []
