"""``executive collect`` end to end on a few episodes: format, resume, determinism."""

from executive.collect import plan_episode
from executive.config.loading import load_cell
from models.dynamics_data import load_dataset
from tests.cli_helpers import run_executive


def test_same_seed_same_draws():
    cell = load_cell("cell_configs/collection.yaml")
    assert plan_episode(cell, "push", 5, 3) == plan_episode(cell, "push", 5, 3)
    assert plan_episode(cell, "push", 5, 3) != plan_episode(cell, "push", 6, 3)
    plans = [plan_episode(cell, "sweep", 0, i) for i in range(30)]
    assert {p.object_count for p in plans} == {2, 3, 4}
    assert all(0.18 <= p.shelf_width_m <= 0.35 for p in plans)


def test_collect_push_then_resume(tmp_path):
    out = tmp_path / "push"
    first = run_executive(
        "collect", "--skill", "push", "--episodes", "2", "--workers", "1", "--seed", "0", "--out", str(out)
    )
    assert first.returncode == 0, first.stderr
    assert "push: 2 recorded, 0 skipped, 0 already" in first.stdout
    attributes, episodes, skipped = load_dataset(out)
    assert attributes["particles_per_object"] == 64 and len(episodes) + len(skipped) == 2
    episode = episodes[0]
    assert episode.labels[0] == "start" and episode.frames >= 2
    frames, objects = episode.object_particles.shape[:2]
    assert episode.object_particles.shape == (frames, objects, 64, 3)
    assert episode.object_is_item.sum() == 1 and episode.gripper_particles.shape == (frames, 32, 3)
    # Resuming the same run adds only the missing episodes.
    second = run_executive(
        "collect", "--skill", "push", "--episodes", "3", "--workers", "1", "--seed", "0", "--out", str(out)
    )
    assert "1 recorded, 0 skipped, 2 already" in second.stdout
    refused = run_executive(
        "collect", "--skill", "push", "--episodes", "3", "--workers", "1", "--seed", "9", "--out", str(out)
    )
    assert refused.returncode == 2 and "was collected with seed=0, not 9" in refused.stderr


def test_not_a_collection_cell_is_bad_input(tmp_path):
    result = run_executive(
        "collect",
        "--cell",
        "cell_configs/shelf_035.yaml",
        "--skill",
        "push",
        "--episodes",
        "1",
        "--out",
        str(tmp_path),
    )
    assert result.returncode == 2 and "not a collection cell" in result.stderr
