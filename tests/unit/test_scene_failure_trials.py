"""A seed whose scene cannot be built is one failed trial with every report key, not a lost run.

The runner's loop (``run_tree_trials``) is the real one; the backend is a scripted session
whose ``reset`` refuses chosen seeds, and a tree run is replaced by a report built with the
real report helpers. The CLI tests also refuse a real cell whose tilt range fits no seed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from executive import cli
from executive.backends.session import SceneError, SimulationError
from executive.cell.report import build_report, not_run_step
from executive.cell.run import RunOptions, run_tree_trials
from executive.config.loading import load_cell
from executive.success_check import SuccessReport

ROOT = Path(__file__).resolve().parents[2]
CELL = ROOT / "cell_configs" / "shelf_018.yaml"
# The run-report contract (executive/cell/report.py): every report has these keys.
REPORT_KEYS = {
    "report_version",
    "success",
    "seed",
    "cell",
    "duration_s",
    "objects",
    "steps",
    "operator_request",
    "interrupted",
    "error",
    "notes",
    "tree_status",
}
STEP_KEYS = set(not_run_step("sweep"))


class ScriptedSession:
    """A session whose scene setup fails for ``refused`` seeds with ``error``."""

    opened: list[ScriptedSession] = []

    def __init__(self, seed: int, refused: dict[int, Exception]):
        self.refused = refused
        self.closed = False
        self.resets: list[int] = []
        ScriptedSession.opened.append(self)
        self._set_up(seed)

    def _set_up(self, seed: int) -> None:
        if seed in self.refused:
            raise self.refused[seed]
        self.seed = seed

    def reset(self, seed: int) -> None:
        assert not self.closed, "reset on a closed session"
        self.resets.append(seed)
        self._set_up(seed)

    def close(self) -> None:
        self.closed = True


def _ran_report(cell, seed: int) -> dict:
    report = build_report(
        config=cell.config,
        seed=seed,
        duration_s=1.0,
        verdict=SuccessReport(success=True, objects=()),
        kinds={},
        roles={},
        steps=[
            {**not_run_step(step.skill), "status": "succeeded", "attempts": 1} for step in cell.config.skills
        ],
    )
    report["tree_status"] = "SUCCESS"
    return report


@pytest.fixture()
def scripted(monkeypatch):
    """Installs the scripted backend; returns the dict of refused seeds to fill in."""
    refused: dict[int, Exception] = {}
    ScriptedSession.opened = []

    def open_cell(cell, seed, *, render=False):
        return ScriptedSession(seed, refused)

    def run_on_session(cell, session, seed, options, **kwargs):
        assert session.seed == seed and not session.closed
        report = _ran_report(cell, seed)
        options.on_report(report)
        return report

    monkeypatch.setattr("executive.cell.run.open_cell", open_cell)
    monkeypatch.setattr("executive.cell.run.run_on_session", run_on_session)
    return refused


def _assert_scene_failure(report: dict, cell, seed: int, words: str) -> None:
    assert set(report) == REPORT_KEYS
    assert report["seed"] == seed and report["cell"] == cell.config.cell_id
    assert report["success"] is False and report["tree_status"] is None
    assert report["error"].startswith("scene: ") and words in report["error"]
    assert report["objects"] == [] and report["operator_request"] is None and report["interrupted"] is None
    assert [step["skill"] for step in report["steps"]] == [step.skill for step in cell.config.skills]
    for step in report["steps"]:
        assert set(step) == STEP_KEYS and step["status"] == "not_run" and step["attempts"] == 0


def test_a_refused_seed_is_one_complete_failed_trial_between_normal_ones(scripted):
    cell = load_cell(CELL)
    scripted[11] = SceneError("shelf_objects.tilt_deg: seed 11: the leaning objects do not fit")
    seen = []
    reports = run_tree_trials(
        cell, [10, 11, 12], RunOptions(heuristic=True, report_scene_failures=True, on_report=seen.append)
    )
    assert [report["seed"] for report in reports] == [10, 11, 12]
    assert seen == reports  # the failed trial is printed like the others
    _assert_scene_failure(reports[1], cell, 11, "seed 11: the leaning objects do not fit")
    for report in (reports[0], reports[2]):
        assert set(report) == REPORT_KEYS and report["success"] is True and report["error"] is None
    # Nothing changed in the session when the scene was refused: the next seed resets it.
    [session] = ScriptedSession.opened
    assert session.resets == [11, 12] and session.closed


def test_a_simulation_error_at_setup_is_a_scene_failure_and_the_next_seed_opens_a_fresh_cell(scripted):
    cell = load_cell(CELL)
    scripted[21] = SimulationError("seed 21: objects interpenetrate at start (shelf_0 / shelf_1, 3.0 mm)")
    reports = run_tree_trials(cell, [20, 21, 22], RunOptions(heuristic=True, report_scene_failures=True))
    assert [report["success"] for report in reports] == [True, False, True]
    _assert_scene_failure(reports[1], cell, 21, "interpenetrate")
    first, second = ScriptedSession.opened
    assert first.closed and first.resets == [21]
    assert second.seed == 22 and second.closed


def test_a_first_seed_that_cannot_be_opened_is_a_failed_trial_and_the_next_opens_the_cell(scripted):
    cell = load_cell(CELL)
    scripted[30] = SceneError("seed 30: no scene")
    reports = run_tree_trials(cell, [30, 31], RunOptions(heuristic=True, report_scene_failures=True))
    _assert_scene_failure(reports[0], cell, 30, "no scene")
    assert reports[1]["success"] is True and ScriptedSession.opened[-1].seed == 31


def test_without_reporting_scene_failures_the_error_propagates(scripted):
    scripted[11] = SceneError("seed 11: no scene")
    with pytest.raises(SceneError, match="seed 11"):
        run_tree_trials(load_cell(CELL), [10, 11, 12], RunOptions(heuristic=True))


def test_trials_with_a_refused_seed_write_every_trial_and_exit_1(scripted, capsys, tmp_path):
    scripted[6] = SceneError("shelf_objects.tilt_deg: seed 6: the leaning objects do not fit")
    report_path = tmp_path / "trials.json"
    argv = ["run", str(CELL), "--heuristic", "--seed", "5", "--trials", "3", "--report", str(report_path)]
    code = cli.main(argv)
    out = capsys.readouterr().out
    assert code == 1
    payload = json.loads(report_path.read_text())
    assert [trial["seed"] for trial in payload["trials"]] == [5, 6, 7]
    assert [trial["error"] for trial in payload["trials"]][::2] == [None, None]
    assert payload["finished"] == 3 and payload["success_rate"] == pytest.approx(2 / 3)
    assert "shelf_018 seed 6: FAILED (scene: shelf_objects.tilt_deg: seed 6: the leaning objects" in out


def _impossible_cell(tmp_path: Path) -> Path:
    data = yaml.safe_load(CELL.read_text())
    data["shelf_objects"]["tilt_deg"] = {"min": 55, "max": 60}  # no row leans this far in 0.18 m
    shutil.copytree(ROOT / "cell_configs" / "catalog", tmp_path / "catalog")
    shutil.copytree(ROOT / "cell_configs" / "demos", tmp_path / "demos")
    path = tmp_path / "steep.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_real_cell_whose_scenes_cannot_be_built_fails_its_trials_with_exit_1(capsys, tmp_path):
    cell = _impossible_cell(tmp_path)
    report_path = tmp_path / "trials.json"
    code = cli.main(["run", str(cell), "--heuristic", "--trials", "2", "--report", str(report_path)])
    out = capsys.readouterr().out
    assert code == 1
    payload = json.loads(report_path.read_text())
    loaded = load_cell(cell)
    for seed, trial in zip((0, 1), payload["trials"], strict=True):
        _assert_scene_failure(trial, loaded, seed, f"shelf_objects.tilt_deg: seed {seed}")
        assert f"shelf_018 seed {seed}: FAILED (scene: shelf_objects.tilt_deg: seed {seed}:" in out
    assert payload["success_rate"] == 0.0 and payload["interrupted"] is None


def test_a_single_run_of_a_scene_that_cannot_be_built_is_still_one_error_line_and_exit_2(capsys, tmp_path):
    cell = _impossible_cell(tmp_path)
    report_path = tmp_path / "run.json"
    code = cli.main(["run", str(cell), "--heuristic", "--report", str(report_path)])
    errors = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(errors) == 1 and errors[0].startswith(f"error: {cell}: shelf_objects.tilt_deg: seed 0:")
    assert not report_path.exists()
