"""The zenoh robot protocol without processes: bit-identical goals, the key layout, the
envelopes, and the simulated driver's copy of a zenoh cell (fast; no simulator, no network)."""

from __future__ import annotations

import json
import math
import random
import struct

import numpy as np
import pytest
import yaml

from executive.backends.zenoh import protocol
from executive.cell.open import UnsupportedCellError, check_supported, open_cell
from executive.commands.robot_server import simulated_copy
from executive.config.loading import load_cell
from executive.config.object_overrides import ExactBox, ExactObjects
from executive.config.schema import SimBackend, ZenohSimulator
from skills.robot import (
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPose,
    KeyPoseSettings,
    MotionGoal,
    PostureGoal,
    RobotState,
)
from skills.scene import GripperState, ObjectState, SceneState, ShelfGeometry
from tests.integration.test_zenoh_robot import ROOT, ZENOH_CELL, zenoh_cell_copy


def _bits(value: float) -> bytes:
    return struct.pack("<d", value)


def _random_goal(rng: random.Random) -> MotionGoal:
    def number() -> float:
        return rng.uniform(-1, 1) * 10 ** rng.randint(-300, 3)

    poses = []
    for index in range(rng.randint(1, 8)):
        quaternion = np.array([rng.gauss(0, 1) for _ in range(4)])
        quaternion /= np.linalg.norm(quaternion)
        poses.append(
            KeyPose(
                position_in_world_m=tuple(np.float64(number()) for _ in range(3)),  # numpy scalars too
                quaternion_wxyz_in_world=tuple(float(v) for v in quaternion),
                settings=KeyPoseSettings(
                    label=f"pose_{index}",
                    gripper=rng.choice(list(GripperCommand)),
                    max_speed_m_s=abs(number()),
                    tolerance_m=abs(number()),
                    tolerance_rad=abs(number()),
                    timeout_s=abs(number()),
                    required=rng.random() < 0.5,
                    gain=number(),
                    cross_gain=None if rng.random() < 0.5 else number(),
                    rotation_gain=number(),
                    wait_for_gripper=rng.random() < 0.5,
                    must_rest=rng.random() < 0.5,
                ),
            )
        )
    return MotionGoal(key_poses=tuple(poses), timeout_s=abs(number()))


def _over_the_wire(goal):
    body = protocol.SendGoalRequest(
        protocol=1, goal_id="g-1", goal=protocol.goal_to_message(goal)
    ).model_dump_json()
    return protocol.goal_from_message(protocol.parse_request("send_goal", body.encode()).goal)


@pytest.mark.parametrize("seed", range(20))
def test_motion_goals_arrive_bit_identical(seed):
    goal = _random_goal(random.Random(seed))
    received = _over_the_wire(goal)
    assert received == goal
    for sent, got in zip(goal.key_poses, received.key_poses):
        for a, b in zip(
            sent.position_in_world_m + sent.quaternion_wxyz_in_world,
            got.position_in_world_m + got.quaternion_wxyz_in_world,
        ):
            assert _bits(float(a)) == _bits(b) and type(b) is float
        assert sent.settings == got.settings


def test_a_key_pose_without_the_press_shape_keys_means_an_isotropic_press():
    body = json.loads(
        protocol.SendGoalRequest(
            protocol=1, goal_id="g-1", goal=protocol.goal_to_message(_random_goal(random.Random(0)))
        ).model_dump_json()
    )
    for pose in body["goal"]["key_poses"]:
        del pose["settings"]["cross_gain"], pose["settings"]["rotation_gain"]
    received = protocol.goal_from_message(protocol.parse_request("send_goal", json.dumps(body).encode()).goal)
    assert all(p.settings.cross_gain is None and p.settings.rotation_gain == 1.0 for p in received.key_poses)


def test_posture_goals_arrive_bit_identical():
    goal = PostureGoal(joint_positions_rad=(0.1, 1 / 3, math.pi, -2e-300, 5e-324, -0.0, 1e300), timeout_s=4.0)
    received = _over_the_wire(goal)
    assert received == goal
    assert [_bits(v) for v in received.joint_positions_rad] == [_bits(v) for v in goal.joint_positions_rad]


def test_scenes_and_statuses_round_trip_exactly():
    box = ObjectState("shelf_0", "shelf", (0.1, 0.03, 0.25), (0.1, -0.2, 0.93), (0.99, 0.0, 0.1411, 0.0), 2)
    scene = SceneState(
        objects=(box,),
        fixtures=(
            ObjectState(
                "table_collision", "fixture", (0.8, 0.8, 0.05), (0.0, -0.25, 0.775), (1.0, 0.0, 0.0, 0.0), 2
            ),
        ),
        shelf=ShelfGeometry((0.0, -0.05, 0.81), 0.0, 0.35, 0.25, 0.4),
        gripper=GripperState((-0.13, 0.0, 0.95), (0.0, 1.0, 0.0, 0.0), 0.085),
        time_s=12.345678901234567,
    )
    body = protocol.result_body(
        protocol.SceneResult(ground_truth=True, source="simulator", scene=protocol.scene_to_message(scene))
    )
    assert protocol.scene_from_message(protocol.parse_reply("scene", body).scene) == scene
    status = GoalStatus(
        "g-2", GoalState.FAILED, 3, 1.25, reason="key pose 'grasp' not reached", reached=(("approach", 0.5),)
    )
    message = protocol.status_to_message(status, "g-2")
    state = protocol.robot_state_to_message(
        RobotState((0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), 0.04, (0.0,) * 7, 3.0, "arm link hit the shelf")
    )
    parsed = protocol.parse_reply(
        "poll", protocol.result_body(protocol.PollResult(status=message, robot=state))
    )
    assert protocol.status_from_message(parsed.status) == status
    assert protocol.robot_state_from_message(parsed.robot).fault == "arm link hit the shelf"
    assert (
        protocol.robot_state_from_message(parsed.robot).closed_fingerpad_distance_m is None
    )  # absent: unknown
    known = RobotState(
        (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), 0.04, (0.0,) * 7, 3.0, closed_fingerpad_distance_m=0.025
    )
    carried = protocol.robot_state_from_message(protocol.robot_state_to_message(known))
    assert carried == known


def test_every_reply_is_a_result_or_a_typed_error():
    error = protocol.parse_reply("poll", protocol.error_body("goal_active", "goal g-1 is still running"))
    assert isinstance(error, protocol.ErrorBody) and error.type == "goal_active"
    assert json.loads(protocol.error_body("internal", "x")) == {
        "protocol": 1,
        "error": {"type": "internal", "description": "x"},
    }
    for bad in (
        '{"protocol": 1}',
        '{"protocol": 1, "error": {"type": "nonsense", "description": ""}}',
        '{"protocol": 2, "result": {}}',
    ):
        with pytest.raises(protocol.ProtocolError):
            protocol.parse_reply("poll", bad)
    for verb, model in protocol.REQUESTS.items():  # every request carries the version
        with pytest.raises(protocol.ProtocolError, match="protocol"):
            protocol.parse_request(verb, "{}")
        assert "protocol" in model.model_fields


@pytest.mark.parametrize(
    ("key", "expected"),
    [
        ("stow/shelf_035/v1/robot/cmd/poll", ("verb", "poll")),
        ("stow/shelf_035/v1/robot/cmd/fly", ("unknown_verb", None)),
        ("stow/shelf_035/v1/robot/cmd/*", ("unknown_verb", None)),
        ("stow/shelf_035/v2/robot/cmd/poll", ("unsupported_protocol", None)),
        ("stow/shelf_035/v1/robot/state", ("unknown_key", None)),
        ("stow/shelf_035/v1/robot/cmd/poll/more", ("unknown_key", None)),
        ("stow/shelf_035/anything", ("unknown_key", None)),
    ],
)
def test_key_layout_routes(key, expected):
    kind, what = protocol.KeyLayout("stow/shelf_035").route(key)
    assert kind == expected[0]
    if expected[1] is not None:
        assert what == expected[1]


def test_key_layout():
    keys = protocol.KeyLayout("stow/shelf_035")
    assert keys.command("send_goal") == "stow/shelf_035/v1/robot/cmd/send_goal"
    assert keys.state == "stow/shelf_035/v1/robot/state"
    assert keys.driver_alive == "stow/shelf_035/v1/alive/driver"
    assert keys.executive_alive == "stow/shelf_035/v1/alive/executive"


def test_the_simulator_block_is_the_sim_backend_without_kind():
    sim_fields = {name: field for name, field in SimBackend.model_fields.items() if name != "kind"}
    assert ZenohSimulator.model_fields.keys() == sim_fields.keys()
    for name, field in ZenohSimulator.model_fields.items():
        assert (field.annotation, field.default, field.metadata) == (
            sim_fields[name].annotation,
            sim_fields[name].default,
            sim_fields[name].metadata,
        ), name


def test_the_driver_simulates_exactly_shelf_035():
    # The zenoh cell's simulated copy is shelf_035.yaml, section for section.
    copy = simulated_copy(load_cell(ZENOH_CELL)).config.model_dump()
    original = load_cell(ROOT / "cell_configs" / "shelf_035.yaml").config.model_dump()
    copy.pop("description"), original.pop("description")
    assert copy == original


def test_simulator_settings_reach_the_copy(tmp_path):
    path = zenoh_cell_copy(tmp_path, 7447, "stow/x")
    data = yaml.safe_load(path.read_text())
    data["backend"]["simulator"] = {"control_rate_hz": 40, "osc_kp": 150.0}
    data["cameras"][0]["intrinsics"] = {"fx_px": 300.0, "fy_px": 300.0, "cx_px": 320.0, "cy_px": 240.0}
    path.write_text(yaml.safe_dump(data))
    backend = simulated_copy(load_cell(path)).config.backend
    assert (backend.kind, backend.control_rate_hz, backend.osc_kp, backend.settle_steps) == (
        "sim",
        40,
        150.0,
        1500,
    )


def test_what_the_zenoh_backend_refuses_before_connecting(tmp_path):
    path = zenoh_cell_copy(tmp_path, 7447, "stow/x")
    data = yaml.safe_load(path.read_text())
    data["perception"] = {"source": "vision"}
    path.write_text(yaml.safe_dump(data))
    check_supported(load_cell(path))  # vision over zenoh: the driver's camera frames
    with pytest.raises(UnsupportedCellError, match="records no video"):
        open_cell(load_cell(zenoh_cell_copy(tmp_path / "other", 7447, "stow/x")), render=True)


def test_multicast_scouting_is_off_unless_the_cell_file_turns_it_on(tmp_path):
    from executive.backends.zenoh.transport import session_config

    assert session_config("client").get_json("scouting/multicast/enabled") == "false"
    assert session_config("router", multicast_scouting=True).get_json("scouting/multicast/enabled") == "true"
    path = zenoh_cell_copy(tmp_path, 7447, "stow/x")
    assert load_cell(path).config.backend.multicast_scouting is False
    data = yaml.safe_load(path.read_text())
    data["backend"]["multicast_scouting"] = True
    path.write_text(yaml.safe_dump(data))
    assert load_cell(path).config.backend.multicast_scouting is True


def test_a_reset_without_objects_is_the_body_of_before():
    """Backwards compatible: the body of a driver before ``objects`` still parses (objects
    None: the cell file's own), and the executive sends no ``objects`` key when it has none."""
    request = protocol.parse_request("reset", b'{"protocol": 1, "seed": 3, "rebuild": false}')
    assert (request.seed, request.rebuild, request.objects) == (3, False, None)
    sent = protocol.ResetRequest(protocol=1, seed=3, rebuild=False).model_dump_json(exclude_none=True)
    assert json.loads(sent) == {"protocol": 1, "seed": 3, "rebuild": False}


def test_a_reset_carries_exact_objects_bit_identical():
    item = ExactBox((0.147, 0.253, 0.037), 0.55)
    contents = (ExactBox((0.16, 0.04, 0.27), 0.4), ExactBox((0.15, 1 / 3 * 0.1, 0.26), 0.3))
    for objects in (ExactObjects(item), ExactObjects(item, contents)):
        body = protocol.ResetRequest(
            protocol=1, seed=0, rebuild=True, objects=protocol.objects_to_message(objects)
        ).model_dump_json(exclude_none=True)
        received = protocol.objects_from_message(protocol.parse_request("reset", body.encode()).objects)
        assert received == objects
        assert all(
            _bits(a) == _bits(b)
            for sent, got in zip(
                (objects.item, *(objects.shelf_objects or ())),
                (received.item, *(received.shelf_objects or ())),
            )
            for a, b in zip((*sent.size_m, sent.mass_kg), (*got.size_m, got.mass_kg))
        )


BOX = {"size_m": [0.147, 0.253, 0.037], "mass_kg": 0.55}


@pytest.mark.parametrize(
    ("objects", "where"),
    [
        ({}, "objects.item"),
        ({"item": None}, "objects.item"),
        ({"item": BOX, "extra": 1}, "objects.extra: unknown key"),
        ({"item": {**BOX, "colour": "red"}}, "objects.item.colour: unknown key"),
        ({"item": {**BOX, "size_m": [0.1, 0.2]}}, "objects.item.size_m"),
        ({"item": {**BOX, "size_m": ["0.1", 0.2, 0.03]}}, "objects.item.size_m.0"),
        ({"item": {**BOX, "size_m": [0.1, -0.2, 0.03]}}, "objects.item.size_m.1"),
        ({"item": {**BOX, "size_m": [0.1, 0.2, 1e300]}}, "objects.item.size_m.2"),
        ({"item": {**BOX, "mass_kg": 0}}, "objects.item.mass_kg"),
        ({"item": {**BOX, "mass_kg": True}}, "objects.item.mass_kg"),
        ({"item": BOX, "shelf_objects": [BOX]}, "objects.shelf_objects"),
        ({"item": BOX, "shelf_objects": [BOX] * 5}, "objects.shelf_objects"),
        ({"item": BOX, "shelf_objects": {"a": BOX}}, "objects.shelf_objects"),
        ([BOX], "objects"),
        ("item", "objects"),
    ],
)
def test_garbage_objects_in_a_reset_are_one_malformed_request_line(objects, where):
    body = json.dumps({"protocol": 1, "seed": 0, "rebuild": True, "objects": objects})
    with pytest.raises(protocol.ProtocolError) as raised:
        protocol.parse_request("reset", body.encode())
    assert raised.value.type == "malformed_request"
    assert where in raised.value.description and "\n" not in raised.value.description


def test_non_finite_object_sizes_in_a_reset_are_refused():
    for number in ("NaN", "Infinity", "-Infinity"):
        body = f'{{"protocol": 1, "seed": 0, "rebuild": true, "objects": {{"item": {{"size_m": [0.1, 0.2, {number}], "mass_kg": 0.5}}}}}}'
        with pytest.raises(protocol.ProtocolError, match="non-finite"):
            protocol.parse_request("reset", body.encode())
