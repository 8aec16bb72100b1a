"""The recorded test errors beside the checkpoints: round trip, merge, refusal of bad files."""

import json

import pytest

from models.test_errors import FORMAT, RecordedErrorsError, read_test_errors, record_test_errors


def test_record_then_read_merges_by_checkpoint_file_name(tmp_path):
    path = tmp_path / "test_errors.json"
    assert read_test_errors(path) == {}
    record_test_errors(
        path, {"models/checkpoints/push_ours.pt": 26.7284}, data="d/push", split="all", episodes=60
    )
    record_test_errors(path, {"x/sweep_ours.pt": 1799.44}, data="d/sweep", split="all", episodes=55)
    assert read_test_errors(path) == {"push_ours.pt": 26.73, "sweep_ours.pt": 1799.44}
    payload = json.loads(path.read_text())
    assert payload["format"] == FORMAT and payload["checkpoints"]["sweep_ours.pt"]["episodes"] == 55


@pytest.mark.parametrize(
    "text", ["{not json", '{"format": "other/1", "checkpoints": {}}', '{"format": "test-errors/1"}']
)
def test_a_malformed_file_is_refused_with_its_name(tmp_path, text):
    path = tmp_path / "test_errors.json"
    path.write_text(text)
    with pytest.raises(RecordedErrorsError, match="test_errors.json"):
        read_test_errors(path)
    with pytest.raises(RecordedErrorsError):
        record_test_errors(path, {"a.pt": 1.0}, data="d", split="all", episodes=1)
    assert path.read_text() == text  # nothing overwritten


def test_the_shipped_checkpoints_have_their_test_errors():
    from executive.skill_planning import CHECKPOINT_DIR

    errors = read_test_errors(CHECKPOINT_DIR / "test_errors.json")
    for skill in ("sweep", "push", "transport"):
        for kind in ("ours", "ours_full", "robocraft", "object"):
            assert errors[f"{skill}_{kind}.pt"] > 0
