"""The cell as gymnasium environments: low-level (end-effector deltas) and primitive-level.

Both open their cell as ``executive run`` does (:func:`executive.cell.open.open_cell` on a
cell read by :func:`executive.config.loading.load_cell`; simulator cells only) and see the
true scene (ground truth), whatever the cell's ``perception.source``. The observation is
:mod:`executive.rl.observations` (object slots, gripper, phase; shelf frame; every entry
clipped to +-:data:`OBSERVATION_BOUND`) and the reward
after every step is the paper's: minus the MSE between the current and the goal object
states, the goal being the demonstration's final keyframe mapped onto the episode's start
scene (:mod:`executive.rl.final_goal`), in units of :data:`REWARD_UNIT_MM2`::

    reward = -mse_mm2(scene after the step) / 1000

Seeds: ``reset(seed=s)`` sets up the cell's scene of seed ``s`` (as ``executive run --seed
s``) and seeds the environment's generator with ``s``; ``reset()`` draws the next scene seed
from that generator, within :data:`executive.rl.seeds.DRAWN_SCENE_SEEDS` (never an
evaluation seed), drawing again where the cell admits no scene. The same seed and actions
give the same episode.

Info: every step's ``info`` holds ``scene_seed`` and ``mse_mm2``; the last step's (terminated
or truncated) also ``final_mse_mm2``, ``final_emd_mm``, ``final_cd_mm`` (the paper's metrics
of :mod:`executive.rl.final_goal`), ``success`` (the cell's success check) and
``item_stowed`` (the item's part of it).

Lifecycle: ``Env(cell=...)`` opens the cell (seconds); ``reset`` before the first ``step``;
``close()`` frees the simulator.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from executive.backends.session import SceneError, SimulationError, UnsupportedCellError
from executive.cell.open import open_cell
from executive.cell.skills import CellSkills
from executive.config.loading import LoadedCell, load_cell
from executive.rl.dependencies import require
from executive.rl.final_goal import FinalGoal, GoalSource
from executive.rl.observations import ObservationLayout
from executive.rl.seeds import DRAWN_SCENE_SEEDS
from executive.success_check import check_success
from skills.execution import ExecutionState
from skills.geometry.rotations import rotation_about
from skills.parameter_spaces import ParameterSpace
from skills.scene import SceneState

gymnasium = require("gymnasium")
spaces = require("gymnasium.spaces")

REWARD_UNIT_MM2 = 1000.0  # reward = -MSE / this: the paper's Table 2 unit (10^3 mm^2)
MAX_SPEED_M_S = 0.35  # a low-level action of 1 moves the target this fast: the primitives' fastest
MAX_ANGULAR_SPEED_RAD_S = 1.2  # ... and turns it this fast (the sim robot's orientation setpoint speed)
GRIPPER_ACTION_INDEX = 6
LOW_LEVEL_ACTION_SIZE = 7
OBSERVATION_BOUND = 10.0  # every entry is clipped to +-this (metres, unit-vector entries, flags, fractions)
DRAWN_SEED_TRIES = 20  # draws of an unseeded reset before it gives up on the cell
FINAL_INFO_KEYS = ("final_mse_mm2", "final_emd_mm", "final_cd_mm", "success", "item_stowed")


def loaded(cell: str | Path | LoadedCell) -> LoadedCell:
    """``cell`` itself, or the cell file it names read by :func:`load_cell`."""
    return cell if isinstance(cell, LoadedCell) else load_cell(cell)


class _CellEnvironment(gymnasium.Env):
    """What both environments share: the cell, seeding, the goal, observation and end metrics.

    Args:
        cell: A cell file or a loaded cell (``backend.kind: sim``, with a demonstration).
        phase_names: The observation's phase entries.
        render_mode: Only None (no rendering).

    Raises:
        executive.config.loading.ConfigError: The cell file is missing or invalid.
        UnsupportedCellError: Not a simulator cell, no demonstration, or a missing checkpoint.
        ValueError: A render mode.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self, cell: str | Path | LoadedCell, *, phase_names: tuple[str, ...], render_mode: str | None
    ):
        if render_mode is not None:
            raise ValueError(f"the stowing environments do not render (got render_mode={render_mode!r})")
        self.render_mode = None
        self.cell = loaded(cell)
        config = self.cell.config
        if config.backend.kind != "sim":
            raise UnsupportedCellError(
                f"backend.kind: the RL environments run on the simulator; they need 'sim' "
                f"(got {config.backend.kind!r})"
            )
        self.chain = tuple(step.skill for step in config.skills)
        self.observation_layout = ObservationLayout(phase_names)
        self.observation_space = spaces.Box(
            -OBSERVATION_BOUND, OBSERVATION_BOUND, shape=(self.observation_layout.size,), dtype=np.float32
        )
        self._goals = GoalSource(self.cell)
        self._session = open_cell(self.cell)
        self.scene_seed: int | None = None
        self._goal: FinalGoal | None = None
        self._skills: CellSkills | None = None

    # -- gymnasium API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Sets up the scene of ``seed`` (or the next drawn one) and returns (observation, info).

        Raises:
            SceneError, SimulationError: ``seed`` was given and the cell cannot set it up.
        """
        super().reset(seed=seed)
        if seed is not None:
            self._session.reset(int(seed))
            self.scene_seed = int(seed)
        else:
            self.scene_seed = self._reset_to_drawn_scene()
        self._skills = CellSkills(self.cell, self._session.robot, self._session.ground_truth)
        start = self._session.ground_truth()
        self._goal = self._goals.goal_for(start, self._skills)
        self._begin_episode()
        return self._observe(start), {"scene_seed": self.scene_seed, "mse_mm2": self._goal.mse_mm2(start)}

    def close(self) -> None:
        """Frees the simulator (idempotent)."""
        session, self._session = getattr(self, "_session", None), None
        if session is not None:
            session.close()

    # -- what the environments define -----------------------------------------------------

    def _begin_episode(self) -> None:
        raise NotImplementedError

    def _phase(self) -> np.ndarray:
        raise NotImplementedError

    # -- shared parts -----------------------------------------------------------------------

    def _reset_to_drawn_scene(self) -> int:
        for _ in range(DRAWN_SEED_TRIES):
            scene_seed = int(self.np_random.integers(DRAWN_SCENE_SEEDS.start, DRAWN_SCENE_SEEDS.stop))
            try:
                self._session.reset(scene_seed)
            except (SceneError, SimulationError):
                continue
            return scene_seed
        raise SceneError(f"no scene of the cell could be set up in {DRAWN_SEED_TRIES} drawn seeds")

    def _require_episode(self) -> FinalGoal:
        if self._goal is None:
            raise RuntimeError("call reset() before step()")
        return self._goal

    def _observe(self, scene: SceneState) -> np.ndarray:
        assert self._goal is not None
        observation = self.observation_layout.encode(scene, self._goal.skill_goal, self._phase())
        return np.clip(observation, -OBSERVATION_BOUND, OBSERVATION_BOUND)

    def _final_info(self, scene: SceneState) -> dict[str, Any]:
        """The paper's metrics and the success check of the episode's last scene."""
        assert self._goal is not None
        errors = self._goal.errors(scene)
        success = self.cell.config.success
        verdict = check_success(
            scene, max_tilt_deg=success.max_tilt_deg, in_shelf_margin_m=success.in_shelf_margin_m
        )
        item = next(obj.name for obj in scene.objects if obj.role == "item")
        return {
            "final_mse_mm2": errors.mse_mm2,
            "final_emd_mm": errors.emd_mm,
            "final_cd_mm": errors.cd_mm,
            "success": bool(verdict.success),
            "item_stowed": bool(next(v for v in verdict.objects if v.name == item).success),
        }


class LowLevelStowingEnv(_CellEnvironment):
    """The cell at the arm controller's rate: one step is one control step.

    Action, shape (7,), each in [-1, 1] (values outside are clipped): ``[dx, dy, dz]`` moves
    the grip-site target from the grip site's current position by ``a * MAX_SPEED_M_S /
    control_rate_hz`` metres along the shelf frame's axes (0.0175 m per step at 20 Hz);
    ``[rx, ry, rz]`` turns it from the current orientation by the rotation vector ``a *
    MAX_ANGULAR_SPEED_RAD_S / control_rate_hz`` radians about the shelf frame's axes (0.06
    rad); the last entry is the gripper command (-1 open ... 1 closed). The cell's OSC
    controller tracks the target for one control step (``backend.control_rate_hz``).

    Observation: :mod:`executive.rl.observations`; phase: ``elapsed_fraction`` (steps taken /
    horizon). Horizon: the cell's skills' time limits at the control rate,
    ``round(sum(max_duration_s) * control_rate_hz)`` steps (940 on shelf_035); the episode is
    truncated after it and never terminated (no terminal state: the arm may touch anything).

    Args:
        cell: A cell file or a loaded cell.
        render_mode: Only None.
    """

    def __init__(self, cell: str | Path | LoadedCell, render_mode: str | None = None):
        super().__init__(cell, phase_names=("elapsed_fraction",), render_mode=render_mode)
        config = self.cell.config
        self.control_rate_hz = float(config.backend.control_rate_hz)
        self.horizon_steps = int(
            round(sum(step.max_duration_s for step in config.skills) * self.control_rate_hz)
        )
        self.position_step_m = MAX_SPEED_M_S / self.control_rate_hz
        self.rotation_step_rad = MAX_ANGULAR_SPEED_RAD_S / self.control_rate_hz
        self.action_space = spaces.Box(-1.0, 1.0, shape=(LOW_LEVEL_ACTION_SIZE,), dtype=np.float32)
        self._steps = 0

    def _begin_episode(self) -> None:
        self._steps = 0

    def _phase(self) -> np.ndarray:
        return np.array([self._steps / self.horizon_steps])

    def step(self, action):
        """One control step; returns (observation, reward, terminated, truncated, info).

        Raises:
            ValueError: An action of the wrong size or with a non-finite entry.
        """
        goal = self._require_episode()
        action = np.asarray(action, np.float64).reshape(-1)
        if action.shape != (LOW_LEVEL_ACTION_SIZE,) or not np.all(np.isfinite(action)):
            raise ValueError(f"expected {LOW_LEVEL_ACTION_SIZE} finite numbers (got {action!r})")
        action = np.clip(action, -1.0, 1.0)
        simulator = self._session.simulator
        gripper = simulator.gripper_state()
        shelf_yaw = rotation_about("z", simulator.shelf_geometry().yaw_rad)
        position = np.asarray(gripper.position_in_world_m) + shelf_yaw @ (action[:3] * self.position_step_m)
        w, x, y, z = gripper.quaternion_wxyz_in_world
        turn = Rotation.from_rotvec(shelf_yaw @ (action[3:6] * self.rotation_step_rad))
        rotation = turn * Rotation.from_quat([x, y, z, w])
        simulator.env.step(np.concatenate([position, rotation.as_rotvec(), [action[GRIPPER_ACTION_INDEX]]]))
        self._steps += 1
        scene = self._session.ground_truth()
        mse_mm2 = goal.mse_mm2(scene)
        truncated = self._steps >= self.horizon_steps
        info: dict[str, Any] = {"scene_seed": self.scene_seed, "mse_mm2": mse_mm2}
        if truncated:
            info.update(self._final_info(scene))
        return self._observe(scene), -mse_mm2 / REWARD_UNIT_MM2, False, truncated, info


class PrimitiveStowingEnv(_CellEnvironment):
    """The cell one primitive at a time: step ``k`` runs the ``k``-th skill of the cell's chain.

    Action, shape (P,) with P the largest parameter count of the chain's skills (4 on
    shelf_035), each in [-1, 1] (clipped): the first ``P_k`` entries are the skill's
    parameters in the normalised space of :class:`skills.parameter_spaces.ParameterSpace`
    (-1 the cell's lower bound, 1 its upper bound, in the order of
    :func:`skills.parameter_spaces.parameter_names`); the rest are ignored. The skill runs to
    its end through :meth:`executive.cell.skills.CellSkills.execute` (settling included), once,
    no retries and no fallbacks (``bench control``'s protocol).

    Observation: :mod:`executive.rl.observations`; phase: one entry per skill of the chain,
    1.0 for the skill the next step runs (all 0 after the last).

    Termination: after the last skill; or after a skill whose execution failed (the chain
    stops there, as in ``bench control``), and then that step's reward counts the skills not
    run as if they had left the scene as it is: ``reward = -(1 + skills_not_run) * mse_mm2 /
    1000``, so the return does not reward failing early. Never truncated. ``info`` also holds
    ``skill``, ``execution_state``, ``reason``, ``parameters`` (physical) and ``skills_not_run``.

    Args:
        cell: A cell file or a loaded cell.
        render_mode: Only None.
    """

    def __init__(self, cell: str | Path | LoadedCell, render_mode: str | None = None):
        cell = loaded(cell)
        chain = tuple(step.skill for step in cell.config.skills)
        super().__init__(
            cell,
            phase_names=tuple(f"next_skill.{index}.{skill}" for index, skill in enumerate(chain)),
            render_mode=render_mode,
        )
        self.parameter_spaces = tuple(
            ParameterSpace.from_bounds(step.skill, step.bounds) for step in self.cell.config.skills
        )
        self.action_size = max(len(space.names) for space in self.parameter_spaces)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action_size,), dtype=np.float32)
        self._index = 0

    def _begin_episode(self) -> None:
        self._index = 0

    def _phase(self) -> np.ndarray:
        phase = np.zeros(len(self.chain))
        if self._index < len(self.chain):
            phase[self._index] = 1.0
        return phase

    def physical_parameters(self, index: int, action) -> dict[str, float]:
        """The physical parameters of chain step ``index`` for ``action`` (clipped to bounds)."""
        space = self.parameter_spaces[index]
        normalised = torch.tensor(np.asarray(action, np.float64)[: len(space.names)])
        physical = space.to_physical(normalised).numpy()
        low, high = (bound.numpy() for bound in space.low_high())
        return {name: float(v) for name, v in zip(space.names, np.clip(physical, low, high))}

    def step(self, action):
        """Runs the next skill; returns (observation, reward, terminated, truncated, info).

        Raises:
            ValueError: An action of the wrong size or with a non-finite entry.
            RuntimeError: A step after the episode ended.
        """
        goal = self._require_episode()
        if self._index >= len(self.chain):
            raise RuntimeError("the episode has ended; call reset()")
        action = np.asarray(action, np.float64).reshape(-1)
        if action.shape != (self.action_size,) or not np.all(np.isfinite(action)):
            raise ValueError(f"expected {self.action_size} finite numbers (got {action!r})")
        skill = self.chain[self._index]
        parameters = self.physical_parameters(self._index, np.clip(action, -1.0, 1.0))
        assert self._skills is not None
        outcome = self._skills.execute(skill, parameters)
        self._index += 1
        failed = outcome.state is not ExecutionState.SUCCEEDED
        skills_not_run = len(self.chain) - self._index if failed else 0
        if failed:
            self._index = len(self.chain)
        scene = self._session.ground_truth()
        mse_mm2 = goal.mse_mm2(scene)
        terminated = self._index >= len(self.chain)
        info: dict[str, Any] = {
            "scene_seed": self.scene_seed,
            "mse_mm2": mse_mm2,
            "skill": skill,
            "execution_state": outcome.state.value,
            "reason": outcome.reason,
            "parameters": parameters,
            "skills_not_run": skills_not_run,
        }
        if terminated:
            info.update(self._final_info(scene))
        reward = -(1 + skills_not_run) * mse_mm2 / REWARD_UNIT_MM2
        return self._observe(scene), reward, terminated, False, info
