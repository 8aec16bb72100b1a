"""The simulated arm behind the :class:`skills.robot.Robot` interface.

:class:`SimRobot` runs goals on a :class:`~executive.backends.sim.cell.SimCell`. Each
``poll()`` advances the simulator by ``control_steps_per_poll`` control steps (50 ms of robot
time each at 20 Hz), so a behavior tree ticking it never waits long.

Motion goals: the OSC controller takes absolute world targets; a setpoint moves towards each
key pose at the pose's speed (positions linearly, orientations by slerp), and the pose
counts as reached when the setpoint is there, the grip site is within tolerance and nearly
at rest (a velocity criterion: a fast move otherwise overshoots about 1 cm), and, where
asked, the fingers have stopped moving. Posture goals run a joint-space PD law with gravity
compensation on the arm's torque actuators, then hand back to OSC at the reached pose.

Safety: any contact of an arm link (not the gripper) with the shelf, the table or the
robot's own mount is a fault (``fixture_contact``, recoverable: :class:`skills.robot.FaultKind`)
that fails the goal and holds the arm. For :data:`CLEAR_FAULT_GRACE_S` of robot time after
``clear_fault`` contacts are not faults, so the arm can back out of the contact it faulted on
(a real Gen3 likewise does not re-read its fault state right after ClearFaults).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from executive.backends.sim.cell import SimCell
from skills.robot import (
    FaultKind,
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPoseSettings,
    MotionGoal,
    PostureGoal,
    RobotState,
)

REST_SPEED_M_S = 0.02  # the grip site counts as at rest below this speed
MAX_ANGULAR_SPEED_RAD_S = 1.2  # orientation setpoint speed
FINGER_REST_SPEED_RAD_S = 0.05  # finger joints count as stopped below this speed
FINGER_REST_STEPS = 3  # ... for this many control steps
POSTURE_KP = 120.0  # joint PD gains of posture goals (per unit inertia-free torque)
POSTURE_KD = 25.0
# The simulated Robotiq 2F-85 closed on nothing: its pads' centres 14.6 mm apart (measured:
# a CLOSE hold of 2 s with an empty hand on shelf_035).
CLOSED_FINGERPAD_DISTANCE_M = 0.0146
CLEAR_FAULT_GRACE_S = 2.0  # robot time after clear_fault during which contacts are not faults


def _quat_to_rotation(quaternion_wxyz) -> Rotation:
    w, x, y, z = quaternion_wxyz
    return Rotation.from_quat([x, y, z, w])


class SimRobot:
    """Kinova3 + Robotiq85 in the simulated cell, behind the Robot interface.

    Args:
        sim: The cell to act in (the robot does not own it).
        control_steps_per_poll: Control steps each ``poll()`` advances.
    """

    def __init__(self, sim: SimCell, *, control_steps_per_poll: int = 1):
        self.sim = sim
        self.control_steps_per_poll = control_steps_per_poll
        self._goal: MotionGoal | PostureGoal | None = None
        self._goal_counter = 0
        self._status: GoalStatus | None = None
        self._gripper_action = -1.0
        self._fault: str | None = None
        self._contact_grace_until_s = -math.inf
        self.on_key_pose_reached: Callable[[str], None] | None = None  # e.g. a data recorder
        self._bind()
        self.home_posture_rad = tuple(float(v) for v in self.sim.env.robots[0].init_qpos)
        self._hold_here()

    # -- setup -------------------------------------------------------------------------

    def _bind(self) -> None:
        robot = self.sim.env.robots[0]
        model = self.sim.model
        self._arm_qpos = np.array(robot._ref_joint_pos_indexes)
        self._arm_qvel = np.array(robot._ref_joint_vel_indexes)
        self._arm_actuators = np.array(robot._ref_arm_joint_actuator_indexes)
        # Joints without limits (the Gen3's 1, 3, 5, 7) turn either way: a posture goes the
        # shortest way round on them; a limited joint must go the way its range allows.
        self._arm_continuous = np.array(
            [not model.jnt_limited[model.joint(name).id] for name in robot.robot_joints]
        )
        self._finger_qvel = np.array(robot._ref_gripper_joint_vel_indexes["right"])
        geom_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
        body_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(model.nbody)]
        self._arm_link_geoms = {
            g
            for g, name in enumerate(geom_names)
            if name.startswith("robot0_") and name != "robot0_base_collision"
        }
        forbidden_bodies = {
            b
            for b, name in enumerate(body_names)
            if name.startswith("fixed_mount0_") or name in ("shelf_root", "table")
        }
        self._forbidden_geoms = {g for g in range(model.ngeom) if model.geom_bodyid[g] in forbidden_bodies}
        self._geom_names = geom_names
        self._control_dt_s = self.sim.env.control_timestep

    def _hold_here(self) -> None:
        state = self.state()
        self._setpoint_position = np.array(state.position_in_world_m)
        self._setpoint_rotation = _quat_to_rotation(state.quaternion_wxyz_in_world)

    # -- Robot interface ---------------------------------------------------------------

    def send_goal(self, goal: MotionGoal | PostureGoal) -> str:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            raise RuntimeError(f"goal {self._status.goal_id} is still running; cancel it first")
        if self._fault is not None:
            raise RuntimeError(f"robot fault: {self._fault}")
        self._goal_counter += 1
        self._goal = goal
        self._goal_started_s = self._time_s()
        self._pose_index = 0
        self._pose_started_s = self._goal_started_s
        self._reached: list[tuple[str, float]] = []
        self._finger_rest_steps = 0
        self._hold_here()
        self._segment_start_m = self._setpoint_position.copy()
        self._status = GoalStatus(
            goal_id=f"goal-{self._goal_counter}", state=GoalState.RUNNING, key_pose_index=0, elapsed_s=0.0
        )
        return self._status.goal_id

    def poll(self) -> GoalStatus:
        if self._status is None:
            raise RuntimeError("no goal has been sent")
        for _ in range(self.control_steps_per_poll):
            if self._status.state is not GoalState.RUNNING:
                break
            if isinstance(self._goal, PostureGoal):
                self._step_posture(self._goal)
            else:
                self._step_motion(self._goal)
        return self._status

    def cancel(self) -> None:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self._end(GoalState.CANCELED, "canceled")
        self._hold_here()

    def stop(self) -> None:
        self.cancel()
        self.hold(1)

    def clear_fault(self) -> None:
        self._fault = None
        self._contact_grace_until_s = self._time_s() + CLEAR_FAULT_GRACE_S

    def state(self) -> RobotState:
        gripper = self.sim.gripper_state()
        return RobotState(
            position_in_world_m=gripper.position_in_world_m,
            quaternion_wxyz_in_world=gripper.quaternion_wxyz_in_world,
            fingerpad_distance_m=gripper.fingerpad_distance_m,
            joint_positions_rad=tuple(float(v) for v in self.sim.data.qpos[self._arm_qpos]),
            time_s=self._time_s(),
            fault=self._fault,
            fault_kind=None if self._fault is None else FaultKind.FIXTURE_CONTACT.value,
            closed_fingerpad_distance_m=CLOSED_FINGERPAD_DISTANCE_M,
        )

    # -- helpers for scripts and tests -------------------------------------------------

    def hold(self, control_steps: int) -> None:
        """Holds the current setpoint for ``control_steps`` (no goal needed)."""
        for _ in range(control_steps):
            self._env_step(self._setpoint_position)

    def run_to_end(self, goal: MotionGoal | PostureGoal) -> GoalStatus:
        """Sends ``goal`` and polls until it ends (blocking; for scripts and tests only)."""
        self.send_goal(goal)
        while (status := self.poll()).state is GoalState.RUNNING:
            pass
        return status

    # -- internals ---------------------------------------------------------------------

    def _time_s(self) -> float:
        return float(self.sim.data.time)

    def _end(self, state: GoalState, reason: str | None) -> None:
        assert self._status is not None
        self._status = GoalStatus(
            goal_id=self._status.goal_id,
            state=state,
            key_pose_index=self._pose_index,
            elapsed_s=self._time_s() - self._goal_started_s,
            reason=reason,
            reached=tuple(self._reached),
        )

    def _update_status(self) -> None:
        self._end(GoalState.RUNNING, None)

    def _env_step(self, commanded_position: np.ndarray, commanded_rotation: Rotation | None = None) -> None:
        rotation_vector = (
            self._setpoint_rotation if commanded_rotation is None else commanded_rotation
        ).as_rotvec()
        action = np.concatenate([commanded_position, rotation_vector, [self._gripper_action]])
        self.sim.env.step(action)

    def _arm_contact(self) -> str | None:
        if self._time_s() < self._contact_grace_until_s:
            return None
        data = self.sim.data
        for index in range(data.ncon):
            contact = data.contact[index]
            a, b = contact.geom1, contact.geom2
            if (a in self._arm_link_geoms and b in self._forbidden_geoms) or (
                b in self._arm_link_geoms and a in self._forbidden_geoms
            ):
                link, other = (a, b) if a in self._arm_link_geoms else (b, a)
                return f"arm link {self._geom_names[link]} hit {self._geom_names[other]}"
        return None

    def _step_motion(self, goal: MotionGoal) -> None:
        pose = goal.key_poses[self._pose_index]
        settings = pose.settings
        self._gripper_action = 1.0 if settings.gripper is GripperCommand.CLOSE else -1.0
        target_position = np.array(pose.position_in_world_m)
        target_rotation = _quat_to_rotation(pose.quaternion_wxyz_in_world)

        # Move the setpoint towards the key pose.
        step_m = settings.max_speed_m_s * self._control_dt_s
        offset = target_position - self._setpoint_position
        distance = float(np.linalg.norm(offset))
        self._setpoint_position = (
            target_position if distance <= step_m else self._setpoint_position + offset * (step_m / distance)
        )
        angle = float((target_rotation * self._setpoint_rotation.inv()).magnitude())
        step_rad = MAX_ANGULAR_SPEED_RAD_S * self._control_dt_s
        if angle <= step_rad:
            self._setpoint_rotation = target_rotation
        else:
            slerp = Slerp([0.0, 1.0], Rotation.concatenate([self._setpoint_rotation, target_rotation]))
            self._setpoint_rotation = slerp(step_rad / angle)

        self._env_step(*self._pressed_setpoint(settings, target_position))

        fault = self._arm_contact()
        if fault is not None:
            self._fault = fault
            self._hold_here()
            self._end(GoalState.FAILED, fault)
            return
        now_s = self._time_s()
        if now_s - self._goal_started_s > goal.timeout_s:
            self._end(
                GoalState.FAILED, f"exceeded the {goal.timeout_s:g} s time limit at key pose '{pose.label}'"
            )
            return

        state = self.sim.gripper_state()
        position_error_m = float(np.linalg.norm(target_position - np.array(state.position_in_world_m)))
        orientation_error_rad = float(
            (target_rotation * _quat_to_rotation(state.quaternion_wxyz_in_world).inv()).magnitude()
        )
        speed_m_s = self._site_speed()
        finger_speed = float(np.abs(self.sim.data.qvel[self._finger_qvel]).max())
        self._finger_rest_steps = self._finger_rest_steps + 1 if finger_speed < FINGER_REST_SPEED_RAD_S else 0
        at_target = (
            distance <= step_m
            and angle <= step_rad
            and position_error_m <= settings.tolerance_m
            and orientation_error_rad <= settings.tolerance_rad
            and (not settings.must_rest or speed_m_s <= REST_SPEED_M_S)
            and (not settings.wait_for_gripper or self._finger_rest_steps >= FINGER_REST_STEPS)
        )
        timed_out = now_s - self._pose_started_s > settings.timeout_s
        if at_target or (timed_out and not settings.required):
            self._reached.append((pose.label, now_s - self._goal_started_s))
            if self.on_key_pose_reached is not None:
                self.on_key_pose_reached(pose.label)
            self._pose_index += 1
            self._pose_started_s = now_s
            self._segment_start_m = self._setpoint_position.copy()
            self._finger_rest_steps = 0
            if self._pose_index == len(goal.key_poses):
                self._end(GoalState.SUCCEEDED, None)
                return
        elif timed_out:
            self._end(
                GoalState.FAILED,
                f"key pose '{pose.label}' not reached within {settings.timeout_s:g} s "
                f"({position_error_m * 1000:.0f} mm, {math.degrees(orientation_error_rad):.1f} deg off)",
            )
            return
        self._update_status()

    def _pressed_setpoint(
        self, settings: KeyPoseSettings, target_position_m: np.ndarray
    ) -> tuple[np.ndarray, Rotation | None]:
        """The position and orientation commanded to the controller this step, (3,) and a rotation
        (None: the setpoint's own).

        With every gain at 1 the setpoint itself. Otherwise the grip site's error from the
        setpoint is scaled: by ``gain`` along the segment's direction of travel (from where
        the setpoint stood when this key pose began to the pose) and by ``cross_gain`` across
        it (isotropically by ``gain`` where ``cross_gain`` is None or the segment has no
        length); the orientation error (rotation vector) by ``rotation_gain``.
        """
        if settings.gain == 1.0 and settings.cross_gain is None and settings.rotation_gain == 1.0:
            return self._setpoint_position, None
        state = self.sim.gripper_state()
        current = np.array(state.position_in_world_m)
        error = self._setpoint_position - current
        travel = target_position_m - self._segment_start_m
        length_m = float(np.linalg.norm(travel))
        if settings.cross_gain is None or length_m < 1e-9:
            commanded = current + settings.gain * error
        else:
            direction = travel / length_m
            along = float(np.dot(error, direction)) * direction
            commanded = current + settings.gain * along + settings.cross_gain * (error - along)
        if settings.rotation_gain == 1.0:
            return commanded, None
        current_rotation = _quat_to_rotation(state.quaternion_wxyz_in_world)
        error_rotvec = (self._setpoint_rotation * current_rotation.inv()).as_rotvec()
        return commanded, Rotation.from_rotvec(settings.rotation_gain * error_rotvec) * current_rotation

    def _site_speed(self) -> float:
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.sim.model, self.sim.data, mujoco.mjtObj.mjOBJ_SITE, self.sim._eef_site_id, velocity, 0
        )
        return float(np.linalg.norm(velocity[3:]))

    def _posture_error_rad(self, target_rad: np.ndarray) -> np.ndarray:
        """Each arm joint's way to ``target_rad`` (n_joints,): the shortest way round on a
        continuous joint; on a limited one the plain difference where it exceeds half a turn
        (wrapping it there drove the joint the short way into its limit, where it stayed:
        joint 4 at -152.4 deg against home's 108.3 deg read 99.3 deg off and never moved).

        NB: within half a turn the wrapped value is kept on every joint, though it equals the
        difference only to the last bit: the chain is chaotic, and a change of 1e-16 rad in
        the first posture reset moved shelf_018's heuristic from 14/20 to 11/20."""
        error = target_rad - self.sim.data.qpos[self._arm_qpos]
        wrapped = (error + np.pi) % (2 * np.pi) - np.pi
        return np.where(self._arm_continuous | (np.abs(error) <= np.pi), wrapped, error)

    def _step_posture(self, goal: PostureGoal) -> None:
        model, data = self.sim.model, self.sim.data
        target = np.array(goal.joint_positions_rad)
        env = self.sim.env
        substeps = int(round(env.control_timestep / env.model_timestep))
        gripper_ctrl = data.ctrl.copy()
        for _ in range(substeps):
            error = self._posture_error_rad(target)
            torque = (
                POSTURE_KP * error - POSTURE_KD * data.qvel[self._arm_qvel] + data.qfrc_bias[self._arm_qvel]
            )
            low, high = model.actuator_ctrlrange[self._arm_actuators].T
            data.ctrl[:] = gripper_ctrl
            data.ctrl[self._arm_actuators] = np.clip(torque, low, high)
            mujoco.mj_step(model, data)
        fault = self._arm_contact()
        if fault is not None:
            self._fault = fault
            self._end(GoalState.FAILED, fault)
            return
        error = np.abs(self._posture_error_rad(target)).max()
        if error <= goal.tolerance_rad and np.abs(data.qvel[self._arm_qvel]).max() < 0.05:
            # Hand back to OSC: its goal becomes the pose just reached.
            mujoco.mj_forward(model, data)
            self._hold_here()
            self._reached.append(("posture", self._time_s() - self._goal_started_s))
            self._end(GoalState.SUCCEEDED, None)
        elif self._time_s() - self._goal_started_s > goal.timeout_s:
            self._end(
                GoalState.FAILED,
                f"posture not reached within {goal.timeout_s:g} s ({math.degrees(error):.1f} deg off)",
            )
        else:
            self._update_status()
