"""``executive collect`` end to end on a few episodes: format, resume, determinism."""

import numpy as np

from executive.collect import plan_episode
from executive.config.loading import load_cell
from models.dynamics.dataset import load_dataset
from tests.cli_helpers import run_executive


def test_same_seed_same_draws():
    cell = load_cell("cell_configs/collection.yaml")
    assert plan_episode(cell, "push", 5, 3) == plan_episode(cell, "push", 5, 3)
    assert plan_episode(cell, "push", 5, 3) != plan_episode(cell, "push", 6, 3)
    plans = [plan_episode(cell, "sweep", 0, i) for i in range(30)]
    assert {p.object_count for p in plans} == {2, 3, 4}
    assert all(0.18 <= p.shelf_width_m <= 0.35 for p in plans)


def test_near_heuristic_draws_come_after_the_uniform_ones():
    cell = load_cell("cell_configs/collection.yaml")
    plain = [plan_episode(cell, "sweep", 0, i) for i in range(40)]
    mixed = [plan_episode(cell, "sweep", 0, i, near_heuristic_fraction=0.5) for i in range(40)]
    # Same cells and uniform parameters as a plain run; about half carry heuristic offsets.
    assert [(p.cell_seed, p.parameters) for p in plain] == [(p.cell_seed, p.parameters) for p in mixed]
    assert all(p.heuristic_offsets is None for p in plain)
    near = [p for p in mixed if p.heuristic_offsets is not None]
    assert 10 <= len(near) <= 30
    assert mixed == [plan_episode(cell, "sweep", 0, i, near_heuristic_fraction=0.5) for i in range(40)]
    widths = {"y_m": 0.34, "h_m": 0.07, "d_m": 0.25, "theta_deg": 60.0}  # the collection cell's bounds
    wide = [plan_episode(cell, "sweep", 0, i, 0.5, "wide") for i in range(40)]
    wide = [p for p in wide if p.heuristic_offsets is not None]
    offsets = [p.heuristic_offsets[name] / width for p in wide for name, width in widths.items()]
    assert 0.08 < float(np.std(offsets)) < 0.25  # WIDE_STD_FRACTION = 0.15 of each width
    # The default band: std 5 mm for lengths, 1.25 deg for angles, on the same draws.
    lengths = [p.heuristic_offsets[name] for p in near for name in ("y_m", "h_m", "d_m")]
    angles = [p.heuristic_offsets["theta_deg"] for p in near]
    assert 0.003 < float(np.std(lengths)) < 0.0075 and 0.6 < float(np.std(angles)) < 2.0
    assert [p.index for p in wide] == [p.index for p in near]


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


def test_workers_end_quietly_when_the_collecting_process_is_killed(tmp_path):
    """SIGKILL of ``executive collect``: its workers end with it (none keeps simulating or
    prints a broken pipe's traceback for an episode nobody will take)."""
    import os
    import signal
    import subprocess
    import sys

    from tests.cli_helpers import ROOT

    command = [sys.executable, "-m", "executive.cli", "collect", "--skill", "push", "--episodes", "40",
               "--workers", "2", "--seed", "5", "--out", str(tmp_path / "push")]  # fmt: skip
    process = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    seen = b""
    while b"recorded=2" not in seen and process.poll() is None:  # episodes under way in both workers
        seen += os.read(process.stderr.fileno(), 4096)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=60)
    rest = process.stderr.read()  # end of file only once every worker holding the pipe is gone
    assert b"Traceback" not in seen + rest, (seen + rest).decode(errors="replace")[-2000:]
