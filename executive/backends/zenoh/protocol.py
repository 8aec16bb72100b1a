"""The robot protocol over eclipse-zenoh, version 1: key expressions and messages.

One cell lives under its ``backend.key_prefix`` (``P``) and the protocol's major version::

    P/v1/robot/cmd/<verb>     queryables of the driver, one per verb (VERBS)
    P/v1/robot/state          the driver's robot state, published after every command
                              that moves the arm (a sequence number rises by one each time)
    P/v1/alive/driver         the driver's liveliness token (declared last, after its queryables)
    P/v1/alive/executive      the executive's liveliness token

A command is a ``get`` on its key whose payload is a JSON request carrying ``protocol: 1``;
the driver answers with exactly one JSON reply, either ``{"protocol": 1, "result": {...}}``
or ``{"protocol": 1, "error": {"type": ..., "description": ...}}`` (:data:`ERROR_TYPES`). Both
sides validate every message against the models below (unknown keys rejected, no type
coercion, finite floats only). Goals travel as they are: every key pose with every setting,
floats in shortest round-trip form, so the driver executes bit-identical goals.

docs/zenoh-robot.md describes the layout, every message with an example, the clock modes,
the timeouts and the errors.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Annotated, Any, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from executive.backends.session import ManifestEntry
from executive.config.object_overrides import ExactBox, ExactObjects
from skills.robot import (
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPose,
    KeyPoseSettings,
    MotionGoal,
    PostureGoal,
    RobotState,
    fault_kind_of,
)
from skills.scene import GripperState, ObjectState, SceneState, ShelfGeometry

PROTOCOL_VERSION = 1
VERBS = ("send_goal", "poll", "cancel", "stop", "clear_fault", "state", "reset", "scene", "info", "frame")
READ_VERBS = ("state", "scene", "info", "frame")  # change nothing on the driver (the others may)
ENCODING = "application/json"

# Timeouts of one call (seconds). A command answers at once (an ack, or one control step in
# lockstep); a reset rebuilds and settles a simulated scene, seconds on a busy machine.
COMMAND_TIMEOUT_S = 2.0
RESET_TIMEOUT_S = 120.0
STATE_RATE_HZ = 50.0  # the driver's state stream, wall time, in both clock modes (ros_kortex: 40)
FRAME_TIMEOUT_S = 10.0  # a frame: rendering and PNG-encoding an image on the driver
CONNECT_TIMEOUT_S = 5.0  # opening the executive's zenoh session on the driver's endpoints

MAX_REQUEST_BYTES = 1_000_000  # a larger body is refused (malformed_request) before parsing
MAX_FRAME_REPLY_BYTES = 16_000_000  # a camera frame's reply (a PNG in base64) may be larger
MAX_KEY_POSES = 64
MAX_JOINTS = 16

ErrorType = Literal[
    "malformed_request",  # not JSON, not an object, or not the verb's schema (the field path says)
    "unsupported_protocol",  # another protocol version, in the body or the key
    "unknown_verb",  # P/v1/robot/cmd/<verb> with a verb not in VERBS
    "unknown_key",  # any other key under the prefix
    "goal_active",  # send_goal while a goal runs (one goal at a time)
    "goal_id_reused",  # send_goal with a goal id this driver has already seen
    "unknown_goal",  # poll for a goal that is not the current one
    "robot_fault",  # send_goal while the robot has a fault (clear_fault first)
    "invalid_goal",  # a well-formed goal the robot cannot run (e.g. the wrong number of joints)
    "not_simulated",  # scene / reset asked of a driver without a simulator
    "reset_failed",  # the seed admits no scene, it cannot be simulated, or its objects break the cell's rules
    "unknown_camera",  # frame of a camera the driver does not serve
    "camera_failed",  # the camera gave no frame
    "internal",  # the driver failed unexpectedly (it logs the traceback and goes on)
]
ERROR_TYPES: tuple[str, ...] = ErrorType.__args__  # type: ignore[attr-defined]

ID_PATTERN = r"^[A-Za-z0-9_.:\-]{1,64}$"  # goal ids: key-expression safe


# ---------------------------------------------------------------------------------------
# Key expressions


@dataclass(frozen=True)
class KeyLayout:
    """The key expressions of one cell (see the module docstring).

    Attributes:
        prefix: The cell's ``backend.key_prefix``.
    """

    prefix: str

    @property
    def root(self) -> str:
        """``P/v1``: everything of this protocol version."""
        return f"{self.prefix}/v{PROTOCOL_VERSION}"

    @property
    def everything(self) -> str:
        """``P/**``: what the driver's one queryable declares (so it can answer any key)."""
        return f"{self.prefix}/**"

    def command(self, verb: str) -> str:
        """``P/v1/robot/cmd/<verb>``."""
        return f"{self.root}/robot/cmd/{verb}"

    @property
    def commands(self) -> str:
        """``P/v1/robot/cmd/**``."""
        return f"{self.root}/robot/cmd/**"

    @property
    def state(self) -> str:
        """``P/v1/robot/state``: the robot state publication."""
        return f"{self.root}/robot/state"

    @property
    def driver_alive(self) -> str:
        """``P/v1/alive/driver``: the driver's liveliness token."""
        return f"{self.root}/alive/driver"

    @property
    def executive_alive(self) -> str:
        """``P/v1/alive/executive``: the executive's liveliness token."""
        return f"{self.root}/alive/executive"

    def route(self, key: str) -> tuple[str, str]:
        """What a query on ``key`` asks for: ``("verb", name)`` for a command key, else
        ``("unsupported_protocol" | "unknown_key", description)``."""
        if not key.startswith(self.prefix + "/"):
            return "unknown_key", f"{key!r} is not under this driver's prefix {self.prefix!r}"
        rest = key[len(self.prefix) + 1 :].split("/")
        if rest[0] != f"v{PROTOCOL_VERSION}":
            if len(rest[0]) > 1 and rest[0][0] == "v" and rest[0][1:].isdigit():
                return "unsupported_protocol", (
                    f"{key!r} asks for protocol {rest[0]}; this driver speaks v{PROTOCOL_VERSION} only"
                )
            return "unknown_key", f"{key!r}: expected {self.root}/robot/cmd/<verb>"
        if len(rest) == 4 and rest[1:3] == ["robot", "cmd"]:
            verb = rest[3]
            if verb in VERBS:
                return "verb", verb
            return "unknown_verb", f"unknown verb {verb!r} on {key!r}; the verbs are {', '.join(VERBS)}"
        if rest[1:] == ["robot", "state"]:
            return (
                "unknown_key",
                f"{key!r} is the state publication: subscribe to it, or query {self.command('state')}",
            )
        return "unknown_key", f"{key!r}: expected {self.root}/robot/cmd/<verb> (verbs: {', '.join(VERBS)})"


# ---------------------------------------------------------------------------------------
# Message models


class Message(BaseModel):
    """Base of every message: unknown keys rejected, no coercion, frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vector3 = tuple[Finite, Finite, Finite]
Quaternion = tuple[Finite, Finite, Finite, Finite]
Label = Annotated[str, Field(min_length=1, max_length=64)]
Name = Annotated[str, Field(min_length=1, max_length=128)]
Text = Annotated[str, Field(max_length=4000)]
GoalId = Annotated[str, Field(pattern=ID_PATTERN)]
Seed = Annotated[int, Field(ge=0, lt=2**32)]
Joints = Annotated[tuple[Finite, ...], Field(min_length=1, max_length=MAX_JOINTS)]
Role = Literal["shelf", "item", "fixture"]
FaultKindName = Literal[
    "fixture_contact", "dropped_item", "missed_grasp", "offline", "stalled", "emergency_stop", "controller"
]
BoxSide = Annotated[float, Field(ge=1e-4, le=10.0, allow_inf_nan=False)]  # m; a cell's rules bound it further
BoxMass = Annotated[float, Field(gt=0, le=1000.0, allow_inf_nan=False)]  # kg
UNIT_QUATERNION_TOLERANCE = 1e-3


def _unit_quaternion(value: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    norm = math.sqrt(sum(v * v for v in value))
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise ValueError(f"must be a unit quaternion (w, x, y, z); its norm is {norm:.6g}")
    return value


class KeyPoseSettingsMessage(Message):
    """:class:`skills.robot.KeyPoseSettings`, every field given except the optional
    ``cross_gain`` (null: as ``gain``) and ``rotation_gain`` (default 1)."""

    label: Label
    gripper: Literal["open", "close"]
    max_speed_m_s: NonNegative
    tolerance_m: NonNegative
    tolerance_rad: NonNegative
    timeout_s: NonNegative
    required: bool
    gain: Finite
    wait_for_gripper: bool
    must_rest: bool
    cross_gain: Finite | None = None
    rotation_gain: Finite = 1.0


class KeyPoseMessage(Message):
    """:class:`skills.robot.KeyPose`."""

    position_in_world_m: Vector3
    quaternion_wxyz_in_world: Quaternion
    settings: KeyPoseSettingsMessage

    @field_validator("quaternion_wxyz_in_world")
    @classmethod
    def _unit(cls, value: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        return _unit_quaternion(value)


class MotionGoalMessage(Message):
    """:class:`skills.robot.MotionGoal`."""

    kind: Literal["motion"]
    key_poses: Annotated[tuple[KeyPoseMessage, ...], Field(min_length=1, max_length=MAX_KEY_POSES)]
    timeout_s: NonNegative


class PostureGoalMessage(Message):
    """:class:`skills.robot.PostureGoal`."""

    kind: Literal["posture"]
    joint_positions_rad: Joints
    timeout_s: NonNegative
    tolerance_rad: NonNegative


GoalMessage = Annotated[MotionGoalMessage | PostureGoalMessage, Field(discriminator="kind")]


class GoalStatusMessage(Message):
    """:class:`skills.robot.GoalStatus`."""

    goal_id: GoalId
    state: Literal["running", "succeeded", "failed", "canceled"]
    key_pose_index: Annotated[int, Field(ge=0)]
    elapsed_s: Finite
    reason: Text | None
    reached: tuple[tuple[Label, Finite], ...]


class RobotStateMessage(Message):
    """:class:`skills.robot.RobotState`."""

    position_in_world_m: Vector3
    quaternion_wxyz_in_world: Quaternion
    fingerpad_distance_m: Finite
    joint_positions_rad: Joints
    time_s: Finite
    fault: Text | None
    # skills.robot.FaultKind's value (null without a fault; absent or null with one reads as
    # "controller", unrecoverable).
    fault_kind: FaultKindName | None = None
    # skills.robot.RobotState.closed_fingerpad_distance_m (absent or null: unknown)
    closed_fingerpad_distance_m: Finite | None = None


class ObjectMessage(Message):
    """:class:`skills.scene.ObjectState`."""

    name: Name
    role: Role
    size_m: Vector3
    position_in_world_m: Vector3
    quaternion_wxyz_in_world: Quaternion
    upright_axis: Annotated[int, Field(ge=0, le=2)]
    catalog_key: Annotated[str, Field(max_length=128)] = ""
    mass_kg: NonNegative | None = None


class ShelfMessage(Message):
    """:class:`skills.scene.ShelfGeometry`."""

    position_in_world_m: Vector3
    yaw_rad: Finite
    width_m: Finite
    depth_m: Finite
    inner_height_m: Finite


class GripperMessage(Message):
    """:class:`skills.scene.GripperState`."""

    position_in_world_m: Vector3
    quaternion_wxyz_in_world: Quaternion
    fingerpad_distance_m: Finite


class SceneMessage(Message):
    """:class:`skills.scene.SceneState`."""

    objects: tuple[ObjectMessage, ...]
    fixtures: tuple[ObjectMessage, ...]
    shelf: ShelfMessage
    gripper: GripperMessage | None
    time_s: Finite


class ManifestEntryMessage(Message):
    """:class:`executive.backends.session.ManifestEntry`."""

    name: Name
    kind: Name
    role: Role
    size_m: Vector3
    texture_key: Name
    upright_axis: Annotated[int, Field(ge=0, le=2)]


# -- requests ----------------------------------------------------------------------------


class Request(Message):
    """Every request carries the protocol version."""

    protocol: Literal[1]


class SendGoalRequest(Request):
    """``send_goal``: start ``goal`` under the executive's ``goal_id`` (never reused)."""

    goal_id: GoalId
    goal: GoalMessage


class PollRequest(Request):
    """``poll``: progress of ``goal_id``; in lockstep the simulator advances one control step."""

    goal_id: GoalId


class CancelRequest(Request):
    """``cancel``: end the current goal as canceled; the arm holds still."""


class StopRequest(Request):
    """``stop``: stop all motion at once (cancels any goal)."""


class ClearFaultRequest(Request):
    """``clear_fault``: acknowledge a fault so goals can be sent again."""


class StateRequest(Request):
    """``state``: the robot state."""


class BoxMessage(Message):
    """:class:`executive.config.object_overrides.ExactBox`: a box of known size and mass."""

    size_m: tuple[BoxSide, BoxSide, BoxSide]  # along the cell object's own x, y, z
    mass_kg: BoxMass


ShelfBoxes = Annotated[tuple[BoxMessage, ...], Field(min_length=2, max_length=4)]  # a cell's 2-4


class SceneObjectsMessage(Message):
    """:class:`executive.config.object_overrides.ExactObjects`: what a reset spawns instead of
    the driver's cell file's own objects (e.g. a stow order's item and bin contents)."""

    item: BoxMessage  # the table item (x across, y along the table edge's normal, z up)
    shelf_objects: ShelfBoxes | None = None  # nearest the lean wall first; None: the cell file's own


class ResetRequest(Request):
    """``reset``: the scene of ``seed`` (simulated driver only).

    ``rebuild``: true sets the scene up as opening the cell on ``seed`` does (a new
    simulator: what an in-process run's first seed gets); false resets the running simulator
    in place (what an in-process run's later seeds get). Both are reproducible; they are not
    bit-identical to each other.

    ``objects``: the scene's objects, validated by the driver against its cell file's rules
    (:func:`executive.config.object_overrides.cell_with_objects`); absent (or null): the cell
    file's own objects. Objects other than the current scene's need a new simulator: the
    driver then rebuilds whatever ``rebuild`` says.
    """

    seed: Seed
    rebuild: bool
    objects: SceneObjectsMessage | None = None


class SceneRequest(Request):
    """``scene``: the true scene (simulated driver only)."""


class InfoRequest(Request):
    """``info``: what the driver is and what it serves."""


class FrameRequest(Request):
    """``frame``: one image of a camera the driver serves."""

    camera: Name


# -- results -----------------------------------------------------------------------------


class GoalAccepted(Message):
    """The ack of ``send_goal``."""

    goal_id: GoalId
    accepted: Literal[True]


class PollResult(Message):
    status: GoalStatusMessage
    robot: RobotStateMessage  # the arm after this poll


class CancelResult(Message):
    status: GoalStatusMessage | None  # None: no goal had been sent
    robot: RobotStateMessage


class StopResult(Message):
    robot: RobotStateMessage


class ClearFaultResult(Message):
    robot: RobotStateMessage


class StateResult(Message):
    robot: RobotStateMessage
    sequence: Annotated[int, Field(ge=0)]  # the state publication's sequence number


class ResetResult(Message):
    seed: Seed
    rebuilt: bool  # a new simulator (rebuild asked, and the driver can)
    manifest: tuple[ManifestEntryMessage, ...]
    home_posture_rad: Joints
    robot: RobotStateMessage
    notes: tuple[Text, ...]


class SceneResult(Message):
    ground_truth: Literal[True]  # the simulator's true scene, not a perception
    source: Literal["simulator"]
    scene: SceneMessage


class IntrinsicsMessage(Message):
    """:class:`perception.camera_model.Intrinsics` (pixels)."""

    fx_px: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    fy_px: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    cx_px: Finite
    cy_px: Finite
    width_px: Annotated[int, Field(ge=1, le=8192)]
    height_px: Annotated[int, Field(ge=1, le=8192)]


class CameraMessage(Message):
    """A camera's calibration, :class:`perception.camera_model.PinholeCamera`."""

    name: Name
    intrinsics: IntrinsicsMessage
    distortion: tuple[Finite, Finite, Finite, Finite, Finite]  # OpenCV k1, k2, p1, p2, k3
    rotation_camera_to_world: tuple[Vector3, Vector3, Vector3]  # rows of the 3 x 3 matrix
    position_in_world_m: Vector3


class FrameResult(Message):
    """One camera image, compressed, with the calibration it was taken with."""

    camera: CameraMessage
    encoding: Literal["png"]  # lossless: what SIFT sees is what the camera saw
    image_base64: Annotated[str, Field(min_length=1, max_length=MAX_FRAME_REPLY_BYTES)]
    robot_time_s: NonNegative  # the robot clock when it was taken


class InfoResult(Message):
    protocol: Literal[1]
    driver: Name  # what serves the robot, for people
    simulated: bool  # whether scene / reset work (ground truth)
    clock: Literal["lockstep", "realtime"]
    cell_id: Name
    seed: Seed | None  # the current scene's seed (simulated driver)
    fresh: bool  # the simulator has not moved since the scene was set up (no goal, no stop)
    control_period_s: (
        Annotated[float, Field(gt=0, allow_inf_nan=False)] | None
    )  # robot time per lockstep poll
    home_posture_rad: Joints
    manifest: tuple[ManifestEntryMessage, ...]
    robot: RobotStateMessage
    notes: tuple[Text, ...]
    cameras: tuple[CameraMessage, ...] = ()  # the cameras ``frame`` serves


class StatePublication(Message):
    """What ``P/v1/robot/state`` carries."""

    protocol: Literal[1]
    sequence: Annotated[int, Field(ge=0)]
    robot: RobotStateMessage


# -- envelopes ---------------------------------------------------------------------------


class ErrorBody(Message):
    type: ErrorType
    description: Text


R = TypeVar("R", bound=Message)


class ResultReply(Message, Generic[R]):
    protocol: Literal[1]
    result: R


class ErrorReply(Message):
    protocol: Literal[1]
    error: ErrorBody


REQUESTS: dict[str, type[Request]] = {
    "send_goal": SendGoalRequest,
    "poll": PollRequest,
    "cancel": CancelRequest,
    "stop": StopRequest,
    "clear_fault": ClearFaultRequest,
    "state": StateRequest,
    "reset": ResetRequest,
    "scene": SceneRequest,
    "info": InfoRequest,
    "frame": FrameRequest,
}
RESULTS: dict[str, type[Message]] = {
    "send_goal": GoalAccepted,
    "poll": PollResult,
    "cancel": CancelResult,
    "stop": StopResult,
    "clear_fault": ClearFaultResult,
    "state": StateResult,
    "reset": ResetResult,
    "scene": SceneResult,
    "info": InfoResult,
    "frame": FrameResult,
}
assert tuple(REQUESTS) == VERBS == tuple(RESULTS)


class ProtocolError(ValueError):
    """A message that is not what the protocol says: ``type`` is an :data:`ErrorType`."""

    def __init__(self, type_: str, description: str):
        super().__init__(description)
        self.type = type_
        self.description = description


def summarise_validation(error: ValidationError, limit: int = 3) -> str:
    """One line: ``field.path: reason`` of the first problems (no pydantic URLs)."""
    parts = []
    details = error.errors(include_url=False)
    for detail in details[:limit]:
        where = ".".join(str(item) for item in detail["loc"]) or "(body)"
        message = "unknown key" if detail["type"] == "extra_forbidden" else detail["msg"]
        parts.append(f"{where}: {message}")
    more = f" (and {len(details) - limit} more)" if len(details) > limit else ""
    return "; ".join(parts) + more


def _json_object(
    payload: bytes | str | None, what: str, limit: int = MAX_REQUEST_BYTES
) -> tuple[dict[str, Any], str]:
    if payload is None or len(payload) == 0:
        raise ProtocolError(
            "malformed_request", f"{what}: empty body; expected a JSON object with protocol: 1"
        )
    if len(payload) > limit:
        raise ProtocolError(
            "malformed_request", f"{what}: body of {len(payload)} bytes exceeds {limit} bytes"
        )
    try:
        text = payload.decode("utf-8") if isinstance(payload, bytes) else payload
    except UnicodeDecodeError:
        raise ProtocolError("malformed_request", f"{what}: body is not UTF-8 text") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except ProtocolError as error:
        raise ProtocolError(error.type, f"{what}: {error.description}") from None
    except (ValueError, RecursionError) as error:
        raise ProtocolError("malformed_request", f"{what}: body is not JSON ({error})") from None
    if not isinstance(data, dict):
        raise ProtocolError(
            "malformed_request", f"{what}: expected a JSON object (got {type(data).__name__})"
        )
    return data, text


def _reject_constant(name: str) -> Any:
    raise ProtocolError("malformed_request", f"non-finite number {name} (floats must be finite)")


def parse_request(verb: str, payload: bytes | str | None) -> Request:
    """The validated request of ``verb``.

    Raises:
        ProtocolError: ``malformed_request`` or ``unsupported_protocol``.
    """
    data, text = _json_object(payload, verb)
    version = data.get("protocol", None)
    if "protocol" not in data:
        raise ProtocolError(
            "malformed_request", f"{verb}: protocol: required (this driver speaks {PROTOCOL_VERSION})"
        )
    if version != PROTOCOL_VERSION or isinstance(version, bool):
        raise ProtocolError(
            "unsupported_protocol",
            f"{verb}: protocol {version!r}; this driver speaks {PROTOCOL_VERSION} only",
        )
    try:
        return REQUESTS[verb].model_validate_json(text)  # JSON mode: lists are tuples
    except ValidationError as error:
        raise ProtocolError("malformed_request", f"{verb}: {summarise_validation(error)}") from None


def parse_reply(verb: str, payload: bytes | str | None) -> Message | ErrorBody:
    """The validated reply to ``verb``: its result model, or the typed error.

    Raises:
        ProtocolError: The reply is not a protocol reply (the driver is broken).
    """
    data, text = _json_object(
        payload, f"reply to {verb}", MAX_FRAME_REPLY_BYTES + 10_000 if verb == "frame" else MAX_REQUEST_BYTES
    )
    if data.get("protocol") != PROTOCOL_VERSION:
        raise ProtocolError(
            "unsupported_protocol",
            f"reply to {verb}: protocol {data.get('protocol')!r}, expected {PROTOCOL_VERSION}",
        )
    try:
        if "error" in data:
            return ErrorReply.model_validate_json(text).error
        return ResultReply[RESULTS[verb]].model_validate_json(text).result  # type: ignore[index]
    except ValidationError as error:
        raise ProtocolError("malformed_request", f"reply to {verb}: {summarise_validation(error)}") from None


def parse_publication(payload: bytes | str | None) -> StatePublication:
    """The validated state publication on ``P/v1/robot/state``.

    Raises:
        ProtocolError: Not a state publication of this protocol.
    """
    data, text = _json_object(payload, "state publication")
    if data.get("protocol") != PROTOCOL_VERSION:
        raise ProtocolError(
            "unsupported_protocol",
            f"state publication: protocol {data.get('protocol')!r}, expected {PROTOCOL_VERSION}",
        )
    try:
        return StatePublication.model_validate_json(text)
    except ValidationError as error:
        raise ProtocolError(
            "malformed_request", f"state publication: {summarise_validation(error)}"
        ) from None


def result_body(result: Message) -> str:
    """The JSON of a result reply."""
    return ResultReply[type(result)](protocol=PROTOCOL_VERSION, result=result).model_dump_json()  # type: ignore[misc]


def error_body(type_: str, description: str) -> str:
    """The JSON of an error reply."""
    return ErrorReply(
        protocol=PROTOCOL_VERSION, error=ErrorBody(type=type_, description=description)
    ).model_dump_json()


# ---------------------------------------------------------------------------------------
# Conversions between the messages and the skills' dataclasses (explicit casts: numpy
# scalars become Python floats and ints, which are the same numbers).


def _floats(values, n: int | None = None) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if n is not None and len(out) != n:
        raise ValueError(f"expected {n} values, got {len(out)}")
    return out


def goal_to_message(goal: MotionGoal | PostureGoal) -> MotionGoalMessage | PostureGoalMessage:
    """A goal as sent (every key pose and setting)."""
    if isinstance(goal, PostureGoal):
        return PostureGoalMessage(
            kind="posture",
            joint_positions_rad=_floats(goal.joint_positions_rad),
            timeout_s=float(goal.timeout_s),
            tolerance_rad=float(goal.tolerance_rad),
        )
    return MotionGoalMessage(
        kind="motion",
        key_poses=tuple(
            KeyPoseMessage(
                position_in_world_m=_floats(pose.position_in_world_m, 3),
                quaternion_wxyz_in_world=_floats(pose.quaternion_wxyz_in_world, 4),
                settings=KeyPoseSettingsMessage(
                    label=pose.settings.label,
                    gripper=GripperCommand(pose.settings.gripper).value,
                    max_speed_m_s=float(pose.settings.max_speed_m_s),
                    tolerance_m=float(pose.settings.tolerance_m),
                    tolerance_rad=float(pose.settings.tolerance_rad),
                    timeout_s=float(pose.settings.timeout_s),
                    required=bool(pose.settings.required),
                    gain=float(pose.settings.gain),
                    wait_for_gripper=bool(pose.settings.wait_for_gripper),
                    must_rest=bool(pose.settings.must_rest),
                    cross_gain=None if pose.settings.cross_gain is None else float(pose.settings.cross_gain),
                    rotation_gain=float(pose.settings.rotation_gain),
                ),
            )
            for pose in goal.key_poses
        ),
        timeout_s=float(goal.timeout_s),
    )


def goal_from_message(message: MotionGoalMessage | PostureGoalMessage) -> MotionGoal | PostureGoal:
    """The goal a message carries."""
    if isinstance(message, PostureGoalMessage):
        return PostureGoal(
            joint_positions_rad=tuple(message.joint_positions_rad),
            timeout_s=message.timeout_s,
            tolerance_rad=message.tolerance_rad,
        )
    return MotionGoal(
        key_poses=tuple(
            KeyPose(
                position_in_world_m=tuple(pose.position_in_world_m),
                quaternion_wxyz_in_world=tuple(pose.quaternion_wxyz_in_world),
                settings=KeyPoseSettings(
                    label=pose.settings.label,
                    gripper=GripperCommand(pose.settings.gripper),
                    max_speed_m_s=pose.settings.max_speed_m_s,
                    tolerance_m=pose.settings.tolerance_m,
                    tolerance_rad=pose.settings.tolerance_rad,
                    timeout_s=pose.settings.timeout_s,
                    required=pose.settings.required,
                    gain=pose.settings.gain,
                    cross_gain=pose.settings.cross_gain,
                    rotation_gain=pose.settings.rotation_gain,
                    wait_for_gripper=pose.settings.wait_for_gripper,
                    must_rest=pose.settings.must_rest,
                ),
            )
            for pose in message.key_poses
        ),
        timeout_s=message.timeout_s,
    )


def status_to_message(status: GoalStatus, goal_id: str) -> GoalStatusMessage:
    """A goal status under the executive's goal id."""
    return GoalStatusMessage(
        goal_id=goal_id,
        state=GoalState(status.state).value,
        key_pose_index=int(status.key_pose_index),
        elapsed_s=float(status.elapsed_s),
        reason=None if status.reason is None else str(status.reason),
        reached=tuple((str(label), float(t)) for label, t in status.reached),
    )


def status_from_message(message: GoalStatusMessage) -> GoalStatus:
    return GoalStatus(
        goal_id=message.goal_id,
        state=GoalState(message.state),
        key_pose_index=message.key_pose_index,
        elapsed_s=message.elapsed_s,
        reason=message.reason,
        reached=tuple((label, t) for label, t in message.reached),
    )


def robot_state_to_message(state: RobotState) -> RobotStateMessage:
    return RobotStateMessage(
        position_in_world_m=_floats(state.position_in_world_m, 3),
        quaternion_wxyz_in_world=_floats(state.quaternion_wxyz_in_world, 4),
        fingerpad_distance_m=float(state.fingerpad_distance_m),
        joint_positions_rad=_floats(state.joint_positions_rad),
        time_s=float(state.time_s),
        fault=None if state.fault is None else str(state.fault),
        fault_kind=None if state.fault is None else fault_kind_of(state.fault_kind).value,
        closed_fingerpad_distance_m=(
            None if state.closed_fingerpad_distance_m is None else float(state.closed_fingerpad_distance_m)
        ),
    )


def robot_state_from_message(message: RobotStateMessage) -> RobotState:
    return RobotState(
        position_in_world_m=tuple(message.position_in_world_m),
        quaternion_wxyz_in_world=tuple(message.quaternion_wxyz_in_world),
        fingerpad_distance_m=message.fingerpad_distance_m,
        joint_positions_rad=tuple(message.joint_positions_rad),
        time_s=message.time_s,
        fault=message.fault,
        fault_kind=None if message.fault is None else fault_kind_of(message.fault_kind).value,
        closed_fingerpad_distance_m=message.closed_fingerpad_distance_m,
    )


def _object_to_message(obj: ObjectState) -> ObjectMessage:
    return ObjectMessage(
        name=obj.name,
        role=obj.role,
        size_m=_floats(obj.size_m, 3),
        position_in_world_m=_floats(obj.position_in_world_m, 3),
        quaternion_wxyz_in_world=_floats(obj.quaternion_wxyz_in_world, 4),
        upright_axis=int(obj.upright_axis),
        catalog_key=obj.catalog_key,
        mass_kg=obj.mass_kg,
    )


def _object_from_message(message: ObjectMessage) -> ObjectState:
    return ObjectState(
        name=message.name,
        role=message.role,
        size_m=tuple(message.size_m),
        position_in_world_m=tuple(message.position_in_world_m),
        quaternion_wxyz_in_world=tuple(message.quaternion_wxyz_in_world),
        upright_axis=message.upright_axis,
        catalog_key=message.catalog_key,
        mass_kg=message.mass_kg,
    )


def camera_to_message(name: str, model) -> CameraMessage:
    """A :class:`perception.camera_model.PinholeCamera` as its message."""
    intrinsics = model.intrinsics
    return CameraMessage(
        name=name,
        intrinsics=IntrinsicsMessage(
            fx_px=float(intrinsics.fx_px), fy_px=float(intrinsics.fy_px), cx_px=float(intrinsics.cx_px),
            cy_px=float(intrinsics.cy_px), width_px=int(intrinsics.width_px), height_px=int(intrinsics.height_px),
        ),
        distortion=tuple(float(v) for v in model.distortion),
        rotation_camera_to_world=tuple(tuple(float(v) for v in row) for row in model.rotation_camera_to_world),
        position_in_world_m=_floats(model.position_in_world_m, 3),
    )  # fmt: skip


def camera_from_message(message: CameraMessage):
    """The :class:`perception.camera_model.PinholeCamera` a message describes."""
    import numpy as np

    from perception.camera_model import Intrinsics, PinholeCamera

    i = message.intrinsics
    return PinholeCamera(
        Intrinsics(i.fx_px, i.fy_px, i.cx_px, i.cy_px, i.width_px, i.height_px),
        tuple(message.distortion),
        np.array(message.rotation_camera_to_world, dtype=float),
        np.array(message.position_in_world_m, dtype=float),
    )


def encode_frame(image_rgb) -> str:
    """An RGB uint8 image (H, W, 3) as base64 PNG text."""
    import base64

    import cv2

    ok, png = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("OpenCV could not encode the frame as PNG")
    return base64.b64encode(png.tobytes()).decode("ascii")


def decode_frame(result: FrameResult):
    """The RGB uint8 image (H, W, 3) of a frame reply.

    Raises:
        ProtocolError: Not base64 PNG, or not the calibrated resolution.
    """
    import base64
    import binascii

    import cv2
    import numpy as np

    try:
        data = base64.b64decode(result.image_base64, validate=True)
    except (binascii.Error, ValueError):
        raise ProtocolError("malformed_request", "frame: image_base64 is not base64") from None
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ProtocolError("malformed_request", "frame: the image is not a PNG")
    expected = (result.camera.intrinsics.height_px, result.camera.intrinsics.width_px)
    if image.shape[:2] != expected:
        raise ProtocolError(
            "malformed_request",
            f"frame: {image.shape[1]}x{image.shape[0]} px, calibrated {expected[1]}x{expected[0]}",
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def scene_to_message(scene: SceneState) -> SceneMessage:
    shelf, gripper = scene.shelf, scene.gripper
    return SceneMessage(
        objects=tuple(_object_to_message(obj) for obj in scene.objects),
        fixtures=tuple(_object_to_message(obj) for obj in scene.fixtures),
        shelf=ShelfMessage(
            position_in_world_m=_floats(shelf.position_in_world_m, 3),
            yaw_rad=float(shelf.yaw_rad),
            width_m=float(shelf.width_m),
            depth_m=float(shelf.depth_m),
            inner_height_m=float(shelf.inner_height_m),
        ),
        gripper=None
        if gripper is None
        else GripperMessage(
            position_in_world_m=_floats(gripper.position_in_world_m, 3),
            quaternion_wxyz_in_world=_floats(gripper.quaternion_wxyz_in_world, 4),
            fingerpad_distance_m=float(gripper.fingerpad_distance_m),
        ),
        time_s=float(scene.time_s),
    )


def scene_from_message(message: SceneMessage) -> SceneState:
    shelf, gripper = message.shelf, message.gripper
    return SceneState(
        objects=tuple(_object_from_message(obj) for obj in message.objects),
        fixtures=tuple(_object_from_message(obj) for obj in message.fixtures),
        shelf=ShelfGeometry(
            position_in_world_m=tuple(shelf.position_in_world_m),
            yaw_rad=shelf.yaw_rad,
            width_m=shelf.width_m,
            depth_m=shelf.depth_m,
            inner_height_m=shelf.inner_height_m,
        ),
        gripper=None
        if gripper is None
        else GripperState(
            position_in_world_m=tuple(gripper.position_in_world_m),
            quaternion_wxyz_in_world=tuple(gripper.quaternion_wxyz_in_world),
            fingerpad_distance_m=gripper.fingerpad_distance_m,
        ),
        time_s=message.time_s,
    )


def manifest_to_message(manifest: tuple[ManifestEntry, ...]) -> tuple[ManifestEntryMessage, ...]:
    return tuple(
        ManifestEntryMessage(
            name=entry.name,
            kind=entry.kind,
            role=entry.role,
            size_m=_floats(entry.size_m, 3),
            texture_key=entry.texture_key,
            upright_axis=int(entry.upright_axis),
        )
        for entry in manifest
    )


def manifest_from_message(entries: tuple[ManifestEntryMessage, ...]) -> tuple[ManifestEntry, ...]:
    return tuple(
        ManifestEntry(
            name=entry.name,
            kind=entry.kind,
            role=entry.role,
            size_m=tuple(entry.size_m),
            texture_key=entry.texture_key,
            upright_axis=entry.upright_axis,
        )
        for entry in entries
    )


def _box_to_message(box: ExactBox) -> BoxMessage:
    return BoxMessage(size_m=_floats(box.size_m, 3), mass_kg=float(box.mass_kg))


def _box_from_message(message: BoxMessage) -> ExactBox:
    return ExactBox(size_m=tuple(message.size_m), mass_kg=message.mass_kg)


def objects_to_message(objects: ExactObjects) -> SceneObjectsMessage:
    """A cell's exact objects as a reset carries them."""
    return SceneObjectsMessage(
        item=_box_to_message(objects.item),
        shelf_objects=None
        if objects.shelf_objects is None
        else tuple(_box_to_message(box) for box in objects.shelf_objects),
    )


def objects_from_message(message: SceneObjectsMessage) -> ExactObjects:
    """The exact objects a reset asks for (still to be checked against the driver's cell)."""
    return ExactObjects(
        item=_box_from_message(message.item),
        shelf_objects=None
        if message.shelf_objects is None
        else tuple(_box_from_message(box) for box in message.shelf_objects),
    )
