"""The RL side of the cell: the gymnasium environments, robosuite.make, training and evaluation.

Short horizons: the low-level episodes here run on shelf_035 with every skill's time limit
cut to 1 s (a 60-step horizon); full episodes run only in the evaluation test.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from executive.config.loading import load_cell  # noqa: E402
from executive.rl.envs import (  # noqa: E402
    FINAL_INFO_KEYS,
    REWARD_UNIT_MM2,
)
from executive.rl.methods import METHODS  # noqa: E402
from executive.rl.observations import ITEM_SLOT, OBJECT_SLOTS, SLOT_FEATURES  # noqa: E402
from executive.rl.registration import LOW_LEVEL_ID, PRIMITIVE_ID  # noqa: E402
from executive.rl.seeds import EVALUATION_SEEDS, SeedError, parse_evaluation_seeds  # noqa: E402
from skills.execution import ExecutionState  # noqa: E402
from tests.cli_helpers import ROOT, run_executive  # noqa: E402

CELL = "cell_configs/shelf_035.yaml"
SHORT_LIMIT_S = 1.0  # every skill's time limit in the short low-level cell: 20 steps each at 20 Hz


def _short_cell():
    cell = load_cell(ROOT / CELL)
    skills = [step.model_copy(update={"max_duration_s": SHORT_LIMIT_S}) for step in cell.config.skills]
    return dataclasses.replace(cell, config=cell.config.model_copy(update={"skills": skills}))


@pytest.fixture(scope="module")
def low_level():
    env = gymnasium.make(LOW_LEVEL_ID, cell=_short_cell())
    yield env.unwrapped
    env.close()


@pytest.fixture(scope="module")
def primitive():
    env = gymnasium.make(PRIMITIVE_ID, cell=ROOT / CELL)
    yield env.unwrapped
    env.close()


def _rollout(env, seed: int, actions: np.ndarray):
    observations, rewards = [env.reset(seed=seed)[0]], []
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), info


# -- the environments ------------------------------------------------------------------------


def test_both_environments_pass_gymnasiums_env_checker(low_level, primitive):
    check_env(low_level)
    check_env(primitive)


def test_the_low_level_horizon_is_the_cells_skill_time_limits_at_the_control_rate(low_level):
    assert low_level.horizon_steps == round(3 * SHORT_LIMIT_S * 20)  # 3 skills, 20 Hz
    full = load_cell(ROOT / CELL).config
    assert round(sum(step.max_duration_s for step in full.skills) * full.backend.control_rate_hz) == 940
    assert low_level.action_space.shape == (7,)
    assert low_level.position_step_m == pytest.approx(0.35 / 20)
    assert low_level.rotation_step_rad == pytest.approx(1.2 / 20)


def test_the_observation_holds_the_scene_in_the_shelf_frame(low_level):
    observation, info = low_level.reset(seed=3)
    names = low_level.observation_layout.names()
    assert len(names) == observation.shape[0] == OBJECT_SLOTS * SLOT_FEATURES + 10 + 1
    assert info["scene_seed"] == 3 and low_level._session.simulator.seed == 3
    scene = low_level._session.ground_truth()
    value = dict(zip(names, observation))
    item = scene.object("item")
    item_in_shelf = scene.shelf.to_shelf_frame(np.array(item.position_in_world_m))
    for axis, expected in zip("xyz", item_in_shelf):
        assert value[f"slot{ITEM_SLOT}.position_in_shelf_m.{axis}"] == pytest.approx(expected, abs=1e-6)
    assert value[f"slot{ITEM_SLOT}.present"] == 1.0
    assert value[f"slot{ITEM_SLOT}.has_goal_pose"] == 1.0
    assert value[f"slot{ITEM_SLOT}.size_m.y"] == pytest.approx(item.size_m[1], abs=1e-6)
    shelf_objects = [obj for obj in scene.objects if obj.role == "shelf"]
    empty = observation[len(shelf_objects) * SLOT_FEATURES : (len(shelf_objects) + 1) * SLOT_FEATURES]
    assert len(shelf_objects) < ITEM_SLOT and not empty.any()  # shelf_035 leaves one slot empty
    assert value["gripper.fingerpad_distance_m"] == pytest.approx(
        scene.gripper.fingerpad_distance_m, abs=1e-6
    )
    assert value["elapsed_fraction"] == 0.0


def test_the_same_seed_and_actions_give_the_same_episode(low_level):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(15, 7))
    first = _rollout(low_level, 3, actions)
    _rollout(low_level, 5, actions[:5])  # another scene in between
    again = _rollout(low_level, 3, actions)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    # An unseeded reset draws the next scene seed from the generator the seed set.
    low_level.reset(seed=3)
    drawn = low_level.reset()[1]["scene_seed"]
    low_level.reset(seed=3)
    assert low_level.reset()[1]["scene_seed"] == drawn and drawn not in EVALUATION_SEEDS


def test_the_reward_is_minus_bench_controls_final_state_mse_in_thousands_of_mm2(low_level):
    from executive.cell.control_benchmark import _final_metrics  # bench control's own metric
    from executive.cell.planning import SkillPlanner, load_planner_parts
    from executive.cell.skills import CellSkills

    low_level.reset(seed=4)
    session = low_level._session
    start = session.ground_truth()
    demonstration, models, _ = load_planner_parts(low_level.cell, kind="ours")
    planner = SkillPlanner(
        low_level.cell, CellSkills(low_level.cell, session.robot, session.ground_truth), demonstration, models
    )
    goal = planner.problem("transport", start)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(low_level.horizon_steps, 7))
    _, rewards, info = _rollout(low_level, 4, actions)
    assert len(rewards) == low_level.horizon_steps  # truncated at the horizon, never terminated
    expected = _final_metrics(goal, session.ground_truth())
    assert (info["final_mse_mm2"], info["final_emd_mm"], info["final_cd_mm"]) == pytest.approx(
        expected, rel=1e-4
    )
    assert rewards[-1] == pytest.approx(-info["final_mse_mm2"] / REWARD_UNIT_MM2)
    assert set(FINAL_INFO_KEYS) <= set(info) and isinstance(info["success"], bool)


def test_a_low_level_action_moves_the_grip_target_along_the_shelf_axes(low_level):
    low_level.reset(seed=0)
    before = np.array(low_level._session.simulator.gripper_state().position_in_world_m)
    for _ in range(10):
        low_level.step(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]))
    after = np.array(low_level._session.simulator.gripper_state().position_in_world_m)
    assert 0.02 < after[2] - before[2] <= 10 * low_level.position_step_m + 1e-3  # up, at most full speed
    assert np.abs((after - before)[:2]).max() < 0.01
    with pytest.raises(ValueError, match="finite"):
        low_level.step(np.full(7, np.nan))


def test_primitive_steps_run_the_cells_chain_and_end_after_the_last(primitive):
    observation, info = primitive.reset(seed=0)
    assert primitive.chain == ("sweep", "push", "transport") and primitive.action_space.shape == (4,)
    start_mse = info["mse_mm2"]
    names = primitive.observation_layout.names()
    for index, skill in enumerate(primitive.chain):
        assert dict(zip(names, observation))[f"next_skill.{index}.{skill}"] == 1.0
        heuristic = primitive._skills.heuristic(skill)
        space = primitive.parameter_spaces[index]
        physical = torch.tensor([heuristic[name] for name in space.names], dtype=torch.float64)
        action = np.zeros(4)
        action[: len(space.names)] = space.to_normalised(physical).numpy()
        observation, reward, terminated, truncated, info = primitive.step(action)
        assert info["skill"] == skill and info["parameters"] == pytest.approx(heuristic, abs=1e-9)
        assert reward == pytest.approx(-info["mse_mm2"] / REWARD_UNIT_MM2)
        assert terminated == (index == 2) and not truncated
    assert info["final_mse_mm2"] < start_mse / 10  # the heuristic chain brings the scene near the goal
    assert not observation[-3:].any()
    with pytest.raises(RuntimeError, match="reset"):
        primitive.step(np.zeros(4))


def test_a_failed_primitive_ends_the_episode_and_charges_the_skills_not_run(primitive, monkeypatch):
    primitive.reset(seed=2)
    execute = primitive._skills.execute

    def failing(skill, parameters):
        outcome = execute(skill, parameters)
        return dataclasses.replace(outcome, state=ExecutionState.FAILED, reason="a fault")

    monkeypatch.setattr(primitive._skills, "execute", failing)
    _, reward, terminated, _, info = primitive.step(np.zeros(4))
    assert terminated and info["skills_not_run"] == 2 and info["execution_state"] == "failed"
    assert reward == pytest.approx(-3 * info["mse_mm2"] / REWARD_UNIT_MM2)
    assert set(FINAL_INFO_KEYS) <= set(info)


def test_evaluation_seeds_are_read_and_checked():
    assert parse_evaluation_seeds("0-19") == list(range(20))
    assert parse_evaluation_seeds("3,0,5-6") == [3, 0, 5, 6]
    for bad in ("0-20", "a", "2,2", "5-3", "-1"):
        with pytest.raises(SeedError):
            parse_evaluation_seeds(bad)


# -- robosuite.make ---------------------------------------------------------------------------


def test_robosuite_make_builds_the_cell_for_the_kinova3_and_refuses_other_robots():
    import robosuite

    import executive.backends.sim.stowing_env  # noqa: F401 - registers StowingCellEnv

    env = robosuite.make("StowingCellEnv", cell=str(ROOT / CELL), seed=0, robots="Kinova3")
    try:
        observation = env.reset()
        assert {"robot0_eef_pos", "robot0_gripper_qpos"} <= set(observation)
        assert [obj for obj in env.objects] == ["shelf_0", "shelf_1", "shelf_2", "item"]
        env.step(np.concatenate([observation["robot0_eef_pos"], [np.pi, 0.0, 0.0], [-1.0]]))
    finally:
        env.close()
    with pytest.raises(ValueError) as refused:
        robosuite.make("StowingCellEnv", cell=str(ROOT / CELL), seed=0, robots="Panda")
    assert str(refused.value) == "StowingCellEnv supports robots='Kinova3' only (got 'Panda')"


# -- training and evaluation ----------------------------------------------------------------


def test_a_short_parameterised_ppo_run_writes_a_policy_that_evaluates(tmp_path):
    from stable_baselines3 import PPO

    out = tmp_path / "policies" / "shelf_035" / "param_ppo"  # bench control's --policies layout
    trained = run_executive(
        "rl", "train", "--method", "param_ppo", "--cell", CELL, "--steps", "3", "--rollout-steps", "3",
        "--envs", "1", "--out", str(out), "--seed", "150", "--no-progress",
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    model = PPO.load(out / "policy.zip", device="cpu")
    assert model.observation_space.shape == (OBJECT_SLOTS * SLOT_FEATURES + 10 + 3,)
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["env_steps"] == 3 and provenance["seed"] == 150 and provenance["cell_id"] == "shelf_035"
    assert provenance["env_id"] == PRIMITIVE_ID and provenance["command"].startswith("executive rl train")
    assert (out / "vecnormalize.pkl").is_file() and (out / "checkpoints" / "step_000000003").is_dir()
    monitor = (out / "logs" / "from_step_000000000.monitor.csv").read_text().splitlines()
    header, episodes = monitor[1].split(","), [row.split(",") for row in monitor[2:]]
    assert header[:4] == ["r", "l", "t", "final_mse_mm2"]
    # Every finished episode is logged with the final-state columns. How the 3 steps fall
    # into episodes depends on the primitives' outcomes (a failed one ends an episode), which
    # differ between CPUs at float level: one episode of 3 on an AVX-512 one, 1 + 2 on an AVX2 one.
    assert episodes and all(len(row) == len(header) for row in episodes)
    lengths = [int(row[header.index("l")]) for row in episodes]
    assert all(length >= 1 for length in lengths) and sum(lengths) <= 3  # an unfinished one is not logged

    report = tmp_path / "eval.json"
    evaluated = run_executive(
        "rl", "eval", "--policy", str(out), "--cell", CELL, "--seeds", "0", "--report", str(report)
    )
    assert evaluated.returncode == 0, evaluated.stderr
    results = json.loads(report.read_text())
    assert [episode["seed"] for episode in results["episodes"]] == [0]
    episode = results["episodes"][0]
    assert {"mse_mm2", "emd_mm", "cd_mm", "success", "item_stowed"} <= set(episode)
    assert results["summary"]["mse_mm2"]["mean"] == episode["mse_mm2"] > 0
    assert "seed 0:" in evaluated.stdout

    # Table 2: bench control scores the same policy on the same seed as rl eval does.
    table = tmp_path / "table2.json"
    benched = run_executive(
        "bench", "control", CELL, "--methods", "param_ppo", "--trials", "1",
        "--policies", str(tmp_path / "policies"), "--report", str(table),
    )  # fmt: skip
    assert benched.returncode == 0, benched.stderr
    assert "MSE mm^2/1000 (the paper's column)" in benched.stdout
    row = json.loads(table.read_text())["rows"]["shelf_035/param_ppo"]
    assert row["trials"] == 1 and row["mse_mm2"]["mean"] == pytest.approx(episode["mse_mm2"], rel=1e-9)
    assert row["success_rate"] == float(episode["success"])
    missing = run_executive(
        "bench", "control", CELL, "--methods", "sac", "--trials", "1", "--policies", str(tmp_path / "policies")
    )  # fmt: skip
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert missing.stderr.startswith("error: sac: ") and "executive rl train --method sac" in missing.stderr


@pytest.mark.parametrize("method", ["ppo", "sac"])
def test_a_low_level_run_resumes_from_its_own_checkpoint(tmp_path, method):
    from executive.rl.training import TrainingError, TrainingRequest, train

    request = TrainingRequest(
        method=method,
        cell_path=ROOT / CELL,
        out=tmp_path / method,
        steps=32,
        seed=101,
        rollout_steps=16 if method == "ppo" else None,
        command="test",
    )
    first = train(request, progress=lambda line: None)
    assert first.env_steps == 32
    with pytest.raises(TrainingError, match="--resume"):
        train(request, progress=lambda line: None)
    resumed = train(dataclasses.replace(request, steps=64, resume=True), progress=lambda line: None)
    assert resumed.env_steps == 64 and resumed.segment_steps == 32
    provenance = json.loads((request.out / "provenance.json").read_text())
    assert [(s["from_step"], s["to_step"]) for s in provenance["segments"]] == [(0, 32), (32, 64)]
    if method == "sac":
        from stable_baselines3 import SAC

        model = SAC.load(request.out / "policy.zip", device="cpu")
        model.load_replay_buffer(request.out / "replay_buffer.pkl")
        # its capacity is the method's full budget, whatever the first run's, so a quarter-budget
        # sweep run resumed to the full budget is the full run
        assert model.replay_buffer.buffer_size == METHODS["sac"].default_steps
        assert model.replay_buffer.pos == 64 // request.envs


@pytest.mark.slow
def test_training_on_two_environment_processes(tmp_path):
    result = run_executive(
        "rl", "train", "--method", "ppo", "--cell", CELL, "--steps", "64", "--rollout-steps", "32",
        "--envs", "2", "--out", str(tmp_path / "ppo"), "--no-progress",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "ppo" / "provenance.json").read_text())["env_steps"] == 64


# -- bad input --------------------------------------------------------------------------------


def _one_error_line(result, *names: str) -> None:
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


def test_bad_input_is_one_error_line_and_exit_2(tmp_path):
    out = str(tmp_path / "out")
    train = ("rl", "train", "--method", "ppo", "--out", out)
    _one_error_line(run_executive(*train, "--cell", CELL, "--seed", "5"), "--seed", "100-199")
    _one_error_line(run_executive(*train, "--cell", "cell_configs/missing.yaml"), "missing.yaml")
    _one_error_line(run_executive(*train, "--cell", "cell_configs/shelf_035_zenoh.yaml"), "backend.kind")
    _one_error_line(run_executive(*train, "--cell", CELL, "--resume"), "--resume")
    evaluate = ("rl", "eval", "--policy", out, "--cell", CELL)
    _one_error_line(run_executive(*evaluate, "--seeds", "0-25"), "--seeds", "0-19")
    _one_error_line(run_executive(*evaluate, "--seeds", "0"), "--policy")
    method = run_executive("rl", "train", "--method", "dqn", "--cell", CELL, "--out", out)
    assert method.returncode == 2 and "Traceback" not in method.stderr and "invalid choice" in method.stderr


def test_without_the_extra_the_executive_works_and_rl_says_how_to_install_it():
    program = (
        "import sys\n"
        "sys.modules['gymnasium'] = sys.modules['stable_baselines3'] = None\n"
        "from executive.cli import main\n"
        "assert main(['validate', 'cell_configs/shelf_035.yaml']) == 0\n"
        "try:\n"
        "    import executive.rl.envs\n"
        "except ImportError as error:\n"
        "    print('import:', error)\n"
        "sys.exit(main(['rl', 'train', '--method', 'ppo', '--cell', 'cell_configs/shelf_035.yaml', "
        "'--out', sys.argv[1]]))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", program, str(ROOT / "build" / "never-written")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    _one_error_line(result, "pip install -e '.[rl]'")
    assert (
        "import: the RL tools need gymnasium, which is not installed: pip install -e '.[rl]'" in result.stdout
    )
    assert not (ROOT / "build" / "never-written").exists()


def test_the_protocol_sweeps_chooses_on_validation_scenes_resumes_the_winner_and_ships_it(
    tmp_path, monkeypatch
):
    """A tiny budget (4 primitives, updates of 2): three sweep runs of 2 steps, one validation
    scene each, the winner resumed to 4 and shipped where bench control reads it."""
    import executive.rl.methods as methods
    import executive.rl.protocol as protocol

    tiny = dataclasses.replace(
        METHODS["param_ppo"],
        default_steps=4,
        checkpoint_every_steps=2,
        hyperparameters={
            **METHODS["param_ppo"].hyperparameters,
            "n_steps": 2,
            "batch_size": 2,
            "n_epochs": 1,
        },
    )
    monkeypatch.setitem(methods.METHODS, "param_ppo", tiny)
    monkeypatch.setattr(protocol, "VALIDATION_SEEDS", range(190, 191))
    work, ship = tmp_path / "work", tmp_path / "policies"
    record = protocol.run_protocol(
        "param_ppo", ROOT / CELL, "shelf_035", work, ship, envs=1, progress=lambda line: None
    )
    assert set(record["points"]) == {"1e-4", "3e-4", "1e-3"}
    scores = {name: point["validation_mse_mm2"] for name, point in record["points"].items()}
    chosen = min(scores, key=scores.get)
    assert protocol.rate_name(record["chosen_learning_rate"]) == chosen
    assert all(point["env_steps"] == 2 for point in record["points"].values())  # scored at the quarter
    shipped = ship / "shelf_035" / "param_ppo"
    provenance = json.loads((shipped / "provenance.json").read_text())
    assert (
        provenance["env_steps"] == 4
        and provenance["selection"]["chosen_learning_rate"] == record["chosen_learning_rate"]
    )
    assert [(s["from_step"], s["to_step"]) for s in provenance["segments"]] == [(0, 2), (2, 4)]
    assert (shipped / "policy.zip").is_file() and (shipped / "vecnormalize.pkl").is_file()
    assert (shipped / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    # a rerun trains nothing again: the sweep's scores and the full run are kept
    again = protocol.run_protocol(
        "param_ppo", ROOT / CELL, "shelf_035", work, ship, envs=1, progress=lambda line: None
    )
    assert again["points"] == record["points"]
    assert len(json.loads((shipped / "provenance.json").read_text())["segments"]) == 2  # no new training
