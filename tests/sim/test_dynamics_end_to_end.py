"""Collect a few episodes, train each model a few steps, evaluate: the whole dynamics path."""

import json

import pytest

from tests.cli_helpers import run_executive


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "push"
    result = run_executive(
        "collect", "--skill", "push", "--episodes", "3", "--workers", "1", "--seed", "4", "--out", str(out)
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.parametrize("model", ["ours", "robocraft", "object"])
def test_train_then_evaluate(dataset, tmp_path, model):
    checkpoint = tmp_path / f"push_{model}.pt"
    trained = run_executive(
        "train",
        "--skill",
        "push",
        "--model",
        model,
        "--data",
        str(dataset),
        "--out",
        str(checkpoint),
        "--steps",
        "3",
    )
    assert trained.returncode == 0, trained.stderr
    figures = json.loads(checkpoint.with_suffix(".json").read_text())
    assert figures["model"] == model and figures["steps"] == 3 and figures["particle_layout"] == "corners"
    report = tmp_path / "table.json"
    evaluated = run_executive(
        "eval-dynamics",
        "--skill",
        "push",
        "--data",
        str(dataset),
        "--split",
        "all",
        str(checkpoint),
        "--report",
        str(report),
    )
    assert evaluated.returncode == 0, evaluated.stderr
    table = json.loads(report.read_text())
    row = table[f"push_{model}"]
    assert row["episodes"] == 3 and set(row) == {"mse_mm2", "emd_mm", "cd_mm", "episodes"}
    assert all(row[key]["mean"] >= 0 for key in ("mse_mm2", "emd_mm", "cd_mm"))
    assert f"| push_{model} |" in evaluated.stdout


def test_max_episodes_limits_the_training_data(dataset, tmp_path):
    # Regression: the CLI accepted --max-episodes but did not pass it on.
    full, limited = tmp_path / "full.pt", tmp_path / "limited.pt"
    for path, extra in ((full, []), (limited, ["--max-episodes", "1"])):
        result = run_executive(
            "train",
            "--skill",
            "push",
            "--model",
            "object",
            "--data",
            str(dataset),
            "--out",
            str(path),
            "--steps",
            "1",
            *extra,
        )
        assert result.returncode == 0, result.stderr
    full_figures = json.loads(full.with_suffix(".json").read_text())
    limited_figures = json.loads(limited.with_suffix(".json").read_text())
    assert limited_figures["max_train_episodes"] == 1
    assert limited_figures["train_transitions"] < full_figures["train_transitions"]


def test_several_data_folders_train_as_one(dataset, tmp_path):
    from models.dynamics.training import load_episode_transitions

    single = len(load_episode_transitions(dataset, "train", layout="corners")[0])
    joined = tmp_path / "joined.pt"
    result = run_executive(
        "train", "--skill", "push", "--model", "object", "--data", str(dataset), "--data", str(dataset),
        "--out", str(joined), "--steps", "1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    figures = json.loads(joined.with_suffix(".json").read_text())
    assert figures["train_transitions"] == 2 * single and figures["data"] == f"{dataset},{dataset}"
    missing = run_executive(
        "train", "--skill", "push", "--model", "object", "--data", str(dataset), "--data", str(tmp_path / "none"),
        "--out", str(tmp_path / "other.pt"),
    )  # fmt: skip
    assert missing.returncode == 2 and "none" in missing.stderr and "Traceback" not in missing.stderr


def test_bad_checkpoint_is_a_clear_error(dataset, tmp_path):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    result = run_executive("eval-dynamics", "--skill", "push", "--data", str(dataset), str(garbage))
    assert result.returncode == 2 and "not a readable checkpoint" in result.stderr


def test_a_retrained_checkpoint_can_be_evaluated_and_its_error_re_recorded(dataset, tmp_path):
    """Regression: eval-dynamics refused a checkpoint changed since its error was recorded,
    so the command the refusal names could not fix it."""
    from models.dynamics.test_errors import test_error_of

    checkpoint, record = tmp_path / "push_ours.pt", tmp_path / "test_errors.json"

    def train_and_record(steps: str) -> None:
        trained = run_executive("train", "--skill", "push", "--model", "ours", "--data", str(dataset),
                                "--out", str(checkpoint), "--steps", steps)  # fmt: skip
        assert trained.returncode == 0, trained.stderr
        evaluated = run_executive("eval-dynamics", "--skill", "push", "--data", str(dataset), "--split", "all",
                                  str(checkpoint), "--record", str(record))  # fmt: skip
        assert evaluated.returncode == 0, evaluated.stderr

    train_and_record("1")
    first = test_error_of(checkpoint)
    train_and_record("4")  # retrained: other weights, so another error
    assert test_error_of(checkpoint) != first


def test_a_model_on_a_subset_of_the_gripper_particles_trains_plans_and_evaluates(dataset, tmp_path):
    from models.dynamics.training import load_model

    checkpoint = tmp_path / "push_ours.pt"
    trained = run_executive("train", "--skill", "push", "--model", "ours", "--data", str(dataset), "--out",
                            str(checkpoint), "--steps", "2", "--gripper-particles", "16")  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    model = load_model(checkpoint, test_error=False)
    assert model.config.gripper_particles == 16
    assert {tuple(layout.shape) for layout in model.gripper_layouts.values()} == {(16, 3)}
    evaluated = run_executive("eval-dynamics", "--skill", "push", "--data", str(dataset), "--split", "all",
                              str(checkpoint))  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr
    bad = run_executive("train", "--skill", "push", "--model", "ours", "--data", str(dataset), "--out",
                        str(tmp_path / "bad.pt"), "--steps", "1", "--gripper-particles", "5")  # fmt: skip
    assert bad.returncode == 2 and "gripper_particles 5 must divide the 32 recorded" in bad.stderr, bad.stderr
