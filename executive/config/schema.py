"""Strict schema of a cell YAML file (``cell_configs/*.yaml``).

Every model forbids unknown keys, so a typo is an error that names its field path. Units
are in the field names. Frames: ``_in_world`` is robosuite's world frame (z up, the robot
base on the -x side of the table looking towards +x); the shelf frame has its origin at
the centre of the front edge of the shelf board's top face, x into the shelf, y along its
width, z up.

Cross-field rules that need the object catalog (deformable items, the free slot) live in
:mod:`executive.config.loading`, which has the catalog at hand.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

if TYPE_CHECKING:
    from skills.primitive import PrimitiveLimits

SHELF_WIDTH_MIN_M = 0.18
SHELF_WIDTH_MAX_M = 0.35
MIN_SHELF_OBJECTS = 2
MAX_SHELF_OBJECTS = 4


class StrictModel(BaseModel):
    """Base of every config model: unknown keys rejected, no type coercion ("0.3" is not a
    number, ``true`` is not 1), values frozen after parsing.

    NB: strict mode only accepts lists for tuples in JSON mode, so files are validated
    through :func:`executive.config.loading.parse_cell_data` (YAML -> JSON -> model).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


def _registered_skill(value: str) -> str:
    # Looked up at validation time, so a primitive registered at run time is accepted; the
    # registry imports the primitives (torch), so not at import time either.
    from skills.registry import skill_names

    known = skill_names()
    if value not in known:
        raise ValueError(f"must be one of the registered skills {', '.join(known)} (got {value!r})")
    return value


SkillName = Annotated[str, AfterValidator(_registered_skill)]
"""A registered skill's name (:mod:`skills.registry`)."""

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Vector3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
PositiveVector3 = tuple[PositiveFloat, PositiveFloat, PositiveFloat]


class FloatRange(StrictModel):
    """A closed interval ``[min, max]``; sampling is uniform within it."""

    min: FiniteFloat  # lower end, in the unit of the key that holds the range
    max: FiniteFloat  # upper end, at least min

    @model_validator(mode="after")
    def _ordered(self) -> FloatRange:
        if self.min > self.max:
            raise ValueError(f"min ({self.min}) must not exceed max ({self.max})")
        return self


class PositiveRange(FloatRange):
    """A :class:`FloatRange` whose values must be strictly positive."""

    @model_validator(mode="after")
    def _positive(self) -> PositiveRange:
        if self.min <= 0:
            raise ValueError(f"must be positive (got min {self.min})")
        return self


class TiltRange(FloatRange):
    """A tilt interval in degrees, within 0-60."""

    @model_validator(mode="after")
    def _plausible(self) -> TiltRange:
        if self.min < 0 or self.max > 60:
            raise ValueError(f"tilt must lie within 0-60 deg (got {self.min}-{self.max})")
        return self


class VectorRange(StrictModel):
    """Per-axis interval of a 3-vector (e.g. box sizes along x, y, z)."""

    min: PositiveVector3  # lower ends along x, y, z, in the unit of the key that holds the range
    max: PositiveVector3  # upper ends along x, y, z, each at least its min

    @model_validator(mode="after")
    def _ordered(self) -> VectorRange:
        for axis, low, high in zip("xyz", self.min, self.max):
            if low > high:
                raise ValueError(f"min {axis} ({low}) must not exceed max {axis} ({high})")
        return self


# ---------------------------------------------------------------------------------------
# Backend


class SimBackend(StrictModel):
    """The robosuite cell."""

    kind: Literal["sim"]  # selects this backend
    control_rate_hz: Annotated[float, Field(gt=0, le=500)] = 20.0  # OSC control rate, Hz
    settle_steps: Annotated[int, Field(ge=0, le=5000)] = 1500  # max physics steps to settle objects
    osc_kp: Annotated[float, Field(gt=0, le=2000)] = 300.0  # OSC stiffness (robosuite default 150)
    multiccd: bool = False  # MuJoCo multi-point convex collision (stops the Robotiq85 closing: keep off)


def _check_port(endpoint: str) -> str:
    port = int(endpoint.rsplit(":", 1)[1])
    if not 1 <= port <= 65535:
        raise ValueError(f"port must be within 1-65535 (got {port})")
    return endpoint


ZenohEndpoint = Annotated[
    str, Field(pattern=r"^(tcp|udp|quic|tls)/[^\s]+:\d{1,5}$"), AfterValidator(_check_port)
]


class ZenohSimulator(StrictModel):
    """What the simulated robot driver (``executive robot-server --sim``) builds: the settings
    of :class:`SimBackend`, without ``kind``, with the same defaults."""

    control_rate_hz: Annotated[float, Field(gt=0, le=500)] = 20.0  # OSC control rate, Hz
    settle_steps: Annotated[int, Field(ge=0, le=5000)] = 1500  # max physics steps to settle objects
    osc_kp: Annotated[float, Field(gt=0, le=2000)] = 300.0  # OSC stiffness (robosuite default 150)
    multiccd: bool = False  # MuJoCo multi-point convex collision (stops the Robotiq85 closing: keep off)


class ZenohBackend(StrictModel):
    """A robot driver reached over eclipse-zenoh (``executive/backends/zenoh``, docs/zenoh-robot.md)."""

    kind: Literal["zenoh"]  # selects this backend
    endpoints: list[ZenohEndpoint] = Field(min_length=1)  # zenoh locators, e.g. tcp/127.0.0.1:7447
    key_prefix: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:\-]+(/[A-Za-z0-9_.:\-]+)*$")]  # e.g. stow/cell_1
    # The simulated driver's settings; None: the simulator's defaults. Read only by
    # ``executive robot-server --sim``: a real driver ignores it.
    simulator: ZenohSimulator | None = None
    # robot_stalled: no new sequence number on the driver's state stream (50 Hz of wall time)
    # for this long, s. Wall time: a frozen driver process is a wall-clock fact.
    stall_timeout_s: Annotated[float, Field(ge=0.2, le=60)] = 1.5
    # Let zenoh also find the driver by multicast on the local network; off: the endpoints only.
    multicast_scouting: bool = False


Backend = Annotated[SimBackend | ZenohBackend, Field(discriminator="kind")]


# ---------------------------------------------------------------------------------------
# Fixtures


class TableConfig(StrictModel):
    """The table the robot stands at; its +y side edge is where the item lies."""

    size_m: PositiveVector3 = (0.8, 0.8, 0.05)  # full extent x, y and top thickness, m
    center_xy_in_world_m: tuple[FiniteFloat, FiniteFloat] = (0.0, -0.25)  # centre of the top, m
    top_height_m: Annotated[float, Field(gt=0.3, lt=1.5)] = 0.8  # height of the top surface, m
    friction: Annotated[float, Field(gt=0, le=5)] = 1.0  # sliding friction coefficient


class RobotConfig(StrictModel):
    """The arm: a Kinova Gen3 (robosuite ``Kinova3``) with a Robotiq 2F-85 gripper."""

    base_xy_in_world_m: tuple[FiniteFloat, FiniteFloat] = (-0.56, 0.0)  # base on the floor mount, m
    # The limits a stow order is checked against (``executive serve``, docs/wms.md).
    # Heaviest item, kg: 1.2 kg is the limit measured for the simulated Kinova3 with the
    # Robotiq85.
    max_payload_kg: Annotated[float, Field(gt=0, le=20)] = 1.2
    # Item thickness, m: 2-5 cm is the range measured for the simulated Kinova3 with the
    # Robotiq85 (the grasp closes across the item's thickness).
    item_thickness_m: PositiveRange = PositiveRange(min=0.02, max=0.05)
    # Widest the fingers open, m: 0.085 m, the Robotiq 2F-85's stroke (its datasheet; the
    # simulated Robotiq85 opens as wide). The grasp closes across the item's thickness.
    gripper_opening_m: Annotated[float, Field(gt=0, le=0.5)] = 0.085


class ShelfPose(StrictModel):
    """Where the shelf's frame sits in the world (front-centre of the board's top face)."""

    position_in_world_m: Vector3  # the shelf frame's origin in the world, m
    yaw_deg: Annotated[float, Field(ge=-180, le=180)] = 0.0  # rotation about world z


class ShelfConfig(StrictModel):
    """An open-front, open-top shelf standing on the table."""

    width_m: float  # inner width between the side walls, m (0.18-0.35)
    depth_m: Annotated[float, Field(ge=0.10, le=0.5)] = 0.25  # inner depth, front to back, m
    wall_height_m: Annotated[float, Field(ge=0.05, le=0.5)] = 0.18  # side/back wall height above the board, m
    wall_thickness_m: Annotated[float, Field(ge=0.003, le=0.05)] = 0.01  # m
    board_thickness_m: Annotated[float, Field(ge=0.003, le=0.05)] = 0.01  # m
    back_wall: bool = True  # whether the shelf has a back wall
    inner_height_m: Annotated[float, Field(ge=0.1, le=1.0)] = (
        0.40  # height above the board that counts as inside, m
    )
    friction: Annotated[float, Field(gt=0, le=5)] = 0.8  # sliding friction coefficient
    pose: ShelfPose  # where the shelf's frame sits in the world

    @field_validator("width_m")
    @classmethod
    def _width_in_range(cls, value: float) -> float:
        if not (math.isfinite(value) and SHELF_WIDTH_MIN_M <= value <= SHELF_WIDTH_MAX_M):
            raise ValueError(f"must be within {SHELF_WIDTH_MIN_M}-{SHELF_WIDTH_MAX_M} m (got {value} m)")
        return value


# ---------------------------------------------------------------------------------------
# Objects


class RandomBox(StrictModel):
    """A box whose size and density are drawn per seed."""

    size_m: VectorRange  # full extent x (depth), y (thickness), z (height), m
    density_kg_m3: PositiveRange  # kg/m^3
    friction: Annotated[float, Field(gt=0, le=5)] = 0.8  # sliding friction coefficient


class ObjectChoice(StrictModel):
    """Exactly one of a catalog object (by key) or a random box."""

    catalog: str | None = None  # key in cell_configs/catalog/objects.yaml
    random_box: RandomBox | None = None  # a box drawn per seed
    tilt_deg: TiltRange | None = None  # overrides the section's tilt range for this object, deg

    @model_validator(mode="after")
    def _exactly_one(self) -> ObjectChoice:
        if (self.catalog is None) == (self.random_box is None):
            raise ValueError("give exactly one of 'catalog' or 'random_box'")
        return self


class ShelfObjectsConfig(StrictModel):
    """The 2-4 objects standing or leaning inside the shelf at start."""

    objects: list[ObjectChoice]  # 2-4 objects: catalog items or random boxes
    tilt_deg: TiltRange = TiltRange(min=18.0, max=30.0)  # lean about the shelf's x axis, deg
    lean_towards: Literal["negative_y", "positive_y", "random"] = "negative_y"  # wall they lean on
    depth_offset_m: FloatRange = FloatRange(min=-0.01, max=0.01)  # object centre vs shelf mid-depth, m
    gap_m: Annotated[float, Field(ge=0.0, le=0.02)] = 0.002  # spacing when placed, before settling, m
    min_free_slot_m: Annotated[float, Field(ge=0.0, le=0.3)] = (
        0.02  # slot left beside upright objects plus item, m
    )

    @field_validator("objects")
    @classmethod
    def _count(cls, value: list[ObjectChoice]) -> list[ObjectChoice]:
        if not MIN_SHELF_OBJECTS <= len(value) <= MAX_SHELF_OBJECTS:
            raise ValueError(
                f"a shelf holds {MIN_SHELF_OBJECTS}-{MAX_SHELF_OBJECTS} objects (got {len(value)})"
            )
        return value


class TableItemConfig(StrictModel):
    """The flat item lying on the table, long axis perpendicular to the table's +y edge."""

    object: ObjectChoice  # the item to stow
    center_x_in_world_m: FiniteFloat = -0.28  # item centre along the table edge, m
    edge_inset_m: FloatRange = FloatRange(min=0.0, max=0.01)  # item end face to table edge, inwards, m
    yaw_deg: FloatRange = FloatRange(min=-3.0, max=3.0)  # yaw noise about z, deg
    upright_axis: Literal["x", "y"] = "y"  # the item's own axis that points up once stowed


# ---------------------------------------------------------------------------------------
# Cameras, skills, thresholds


class CameraIntrinsics(StrictModel):
    """Calibrated pinhole intrinsics (OpenCV convention: pixel centres at integers)."""

    fx_px: PositiveFloat  # focal length along image x, px
    fy_px: PositiveFloat  # focal length along image y, px
    cx_px: FiniteFloat  # principal point x, px
    cy_px: FiniteFloat  # principal point y, px


class CameraConfig(StrictModel):
    """A pinhole camera and its calibration.

    Extrinsics are the optical centre and the point it looks at (image up is world +z
    projected, or world +x when looking straight down). Intrinsics default to an ideal
    camera of ``fov_y_deg`` (square pixels, centred principal point), which is what the
    simulator renders; a real camera gives its calibrated ``intrinsics`` and
    ``distortion`` instead.
    """

    # The camera's name: ``top`` (over the table) and ``side`` (facing the shelf's open front)
    # are the ones perception reads.
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    position_in_world_m: Vector3  # the optical centre, m
    look_at_in_world_m: Vector3  # a point on the optical axis, m
    resolution_px: tuple[Annotated[int, Field(ge=16, le=4096)], Annotated[int, Field(ge=16, le=4096)]] = (
        320,
        240,
    )  # width, height
    fov_y_deg: Annotated[float, Field(gt=5, lt=170)] = 60.0  # vertical field of view, deg
    intrinsics: CameraIntrinsics | None = None  # calibrated intrinsics (overrides fov_y_deg), px
    distortion: tuple[FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat, FiniteFloat] | None = (
        None  # OpenCV k1, k2, p1, p2, k3 (unitless); None for none
    )

    @model_validator(mode="after")
    def _distinct_points(self) -> CameraConfig:
        if math.dist(self.position_in_world_m, self.look_at_in_world_m) < 1e-3:
            raise ValueError("look_at_in_world_m must differ from position_in_world_m")
        return self

    @model_validator(mode="after")
    def _principal_point_inside(self) -> CameraConfig:
        if self.intrinsics is not None:
            width, height = self.resolution_px
            if not (0 <= self.intrinsics.cx_px < width and 0 <= self.intrinsics.cy_px < height):
                raise ValueError(
                    f"intrinsics: principal point ({self.intrinsics.cx_px}, {self.intrinsics.cy_px}) "
                    f"lies outside the {width}x{height} image"
                )
        return self


FallbackName = Literal["replan", "heuristic", "operator", "abort"]


class PlannerBudget(StrictModel):
    """How much search one plan may spend."""

    # The search (models/planning/optimisers.py): random shooting, the cross-entropy method, or
    # gradient descent through the model from the best random candidates.
    optimizer: Literal["random_shooting", "cem", "gradient_descent"] = "random_shooting"
    samples: Annotated[int, Field(ge=1, le=1_000_000)] = 1000  # candidates in total per plan
    iterations: Annotated[int, Field(ge=1, le=1000)] = (
        1  # CEM iterations (gradient descent: random, then a line search along gradients)
    )
    time_limit_s: Annotated[float, Field(gt=0, le=600)] = 2.0  # wall-clock cap per plan, s
    # Where the search looks first: ``heuristic`` evaluates the skill's heuristic parameters
    # for the perceived scene and draws ``prior_fraction`` of the random samples around them
    # (std ``prior_spread`` of each bound's width); ``none`` samples the bounds only.
    prior: Literal["heuristic", "none"] = "heuristic"
    prior_fraction: Annotated[float, Field(ge=0, le=1)] = 0.5  # share of samples drawn around the prior
    prior_spread: Annotated[float, Field(gt=0, le=1)] = 0.15  # their std, as a share of each bound's width
    # ``test_error``: keep the prior unless the model predicts a gain larger than its own
    # measured test MSE (models/checkpoints/test_errors.json); ``none``: the best prediction wins.
    trust_margin: Literal["test_error", "none"] = "test_error"
    # What a plan minimises (models/planning/costs.py): ``keyframe``, the predicted distance
    # to the demonstration's keyframe plus upright, inside and collision terms; ``success``,
    # the predicted violation of the cell's success check (tilt above success.max_tilt_deg,
    # corners beyond success.in_shelf_margin_m, the worst object), the keyframe cost only
    # breaking ties.
    cost: Literal["keyframe", "success"] = "keyframe"
    # Processes that score the search's candidates, one CPU core each (models/planning/rollout_pool.py):
    # the same plans bit for bit, 1.1-1.3x faster on 2 cores than torch's 2 threads in one
    # process. 0: score in the planning process. Started once per run, about 2 s, while the
    # simulator loads.
    workers: Annotated[int, Field(ge=0, le=64)] = 0


class PlannerOverrides(StrictModel):
    """Partial :class:`PlannerBudget` for a fallback step."""

    # Each key replaces the cell's ``planner`` key of the same name for this step; null keeps it.
    optimizer: Literal["random_shooting", "cem", "gradient_descent"] | None = None
    samples: Annotated[int, Field(ge=1, le=1_000_000)] | None = None  # candidates in total per plan
    iterations: Annotated[int, Field(ge=1, le=1000)] | None = None  # CEM iterations
    time_limit_s: Annotated[float, Field(gt=0, le=600)] | None = None  # wall-clock cap per plan, s
    prior: Literal["heuristic", "none"] | None = None  # where the search looks first
    prior_fraction: Annotated[float, Field(ge=0, le=1)] | None = None  # share of samples around the prior
    prior_spread: Annotated[float, Field(gt=0, le=1)] | None = None  # their std, share of each bound's width
    trust_margin: Literal["test_error", "none"] | None = None  # when a plan may replace the prior
    cost: Literal["keyframe", "success"] | None = None  # what the plan minimises


class SkillFallback(StrictModel):
    """A fallback that runs a skill step (e.g. sweep again before transport again)."""

    skill: SkillName  # a registered skill: sweep, push or transport
    bounds: dict[str, tuple[FiniteFloat, FiniteFloat]] | None = None  # parameter bound overrides
    planner: PlannerOverrides | None = None  # planner budget overrides for this step

    @field_validator("bounds")
    @classmethod
    def _known_bounds(
        cls, value: dict[str, tuple[float, float]] | None, info: ValidationInfo
    ) -> dict[str, tuple[float, float]] | None:
        if value is not None and "skill" in info.data:
            _check_bounds(info.data["skill"], value, require_all=False)
        return value


# The tags below appear in pydantic's error paths; loading.py drops them (they name no field).
Fallback = Annotated[
    Annotated[FallbackName, Tag("named_fallback")] | Annotated[SkillFallback, Tag("skill_fallback")],
    Discriminator(lambda value: "named_fallback" if isinstance(value, str) else "skill_fallback"),
]


class SkillStep(StrictModel):
    """One step of the skill sequence with its parameter bounds and recovery."""

    skill: SkillName  # a registered skill: sweep, push or transport, in that order
    bounds: dict[str, tuple[FiniteFloat, FiniteFloat]]  # parameter name -> (min, max), in its unit
    max_duration_s: Annotated[float, Field(gt=0, le=120)]  # T_skl: execution time limit, s
    retry: Annotated[int, Field(ge=0, le=10)] = 0  # extra attempts, each re-perceived and re-planned
    fallbacks: list[Fallback] = []  # tried in order once retries are spent

    @field_validator("bounds")
    @classmethod
    def _bounds_complete(
        cls, value: dict[str, tuple[float, float]], info: ValidationInfo
    ) -> dict[str, tuple[float, float]]:
        if "skill" in info.data:
            _check_bounds(info.data["skill"], value, require_all=True)
        return value


def _check_bounds(skill: str, bounds: dict[str, tuple[float, float]], *, require_all: bool) -> None:
    from skills.registry import parameter_specs

    specs = {spec.name: spec for spec in parameter_specs(skill)}
    unknown = sorted(set(bounds) - set(specs))
    if unknown:
        raise ValueError(f"unknown {skill} parameter(s) {unknown}; expected {sorted(specs)}")
    missing = sorted(set(specs) - set(bounds))
    if require_all and missing:
        raise ValueError(f"missing bounds for {skill} parameter(s) {missing}")
    for name, (low, high) in bounds.items():
        spec = specs[name]
        if low > high:
            raise ValueError(f"{name}: min ({low}) must not exceed max ({high})")
        if low < spec.hard_min or high > spec.hard_max:
            raise ValueError(
                f"{name}: ({low}, {high}) outside the hard limits "
                f"({spec.hard_min}, {spec.hard_max}) of {skill}"
            )


class SuccessConfig(StrictModel):
    """The cell's success check (the paper's: every object inside and upright)."""

    max_tilt_deg: Annotated[float, Field(gt=0, le=90)] = 10.0  # allowed tilt from upright, deg
    in_shelf_margin_m: Annotated[float, Field(ge=0, le=0.1)] = 0.01  # corners may protrude this far, m


class ModelConfig(StrictModel):
    """Which learned dynamics model plans each skill (``models/checkpoints/`` ships them)."""

    # The model family: ours (particles, dynamic-static edges), robocraft (particles) or object
    # (one node per object); the checkpoint is models/checkpoints/{skill}_{kind}.pt.
    kind: Literal["ours", "robocraft", "object"] = "ours"
    checkpoints: dict[SkillName, str] = {}  # skill -> checkpoint path
    # torch.compile each model's message passing: plans 1.1-1.7x faster after a one-time
    # compile per model on its first plans (5-30 s; less with a warm inductor cache).
    compile: bool = False
    # A second model per skill that must confirm a planned gain over the heuristic prior:
    # the checkpoint kind of models/checkpoints/{skill}_{kind}.pt (e.g. ``ours_p16``), or
    # null for none. A candidate replaces the prior only if both models predict it is better
    # by more than their own test errors (planner.trust_margin). Costs one 2-candidate
    # rollout of the second model per plan.
    second_opinion: Annotated[str, Field(pattern=r"^[a-z0-9_]+$")] | None = None
    # Further models per skill that re-score each plan's best candidates with the first
    # (models/planning/planner.py, Ensemble): checkpoint kinds of models/checkpoints/{skill}_{kind}.pt
    # (e.g. ``ours_e1``); a skill without such a file plans with its one model. A candidate's
    # cost is the members' mean plus ensemble_spread_weight x their std, and the best
    # replaces the heuristic only if the members agree that it gains by more than that spread.
    ensemble: list[Annotated[str, Field(pattern=r"^[a-z0-9_]+$")]] = []
    ensemble_top_k: Annotated[int, Field(ge=1, le=1000)] = 16  # candidates the members score per plan
    ensemble_spread_weight: Annotated[float, Field(ge=0, le=10)] = 1.0  # std multiple added to the mean cost
    # How wrong the masses the models are given may be (a warehouse's records are not exact):
    # each object's known mass (the catalog's for a catalog item, the draw's for a random box)
    # times a factor uniform in [1 - f, 1 + f], one per object and scene seed
    # (executive/cell/known_masses.py). 0: exact; the generalisation suite uses 0.2.
    mass_error_fraction: Annotated[float, Field(ge=0, le=0.5)] = 0.0


class IntRange(StrictModel):
    """A closed integer interval ``[min, max]``."""

    min: int  # lower end
    max: int  # upper end, at least min

    @model_validator(mode="after")
    def _ordered(self) -> IntRange:
        if self.min > self.max:
            raise ValueError(f"min ({self.min}) must not exceed max ({self.max})")
        return self


class CollectionConfig(StrictModel):
    """How ``executive collect`` varies the cell per episode (dynamics data, not a real cell).

    Each episode draws a shelf width and an object count; the first ``count`` entries of
    ``shelf_objects.objects`` are used, with their own size, density and tilt ranges.
    """

    shelf_width_m: FloatRange  # m, within 0.18-0.35
    shelf_object_count: IntRange  # within 2 and the number of listed shelf objects

    @field_validator("shelf_width_m")
    @classmethod
    def _width(cls, value: FloatRange) -> FloatRange:
        if value.min < SHELF_WIDTH_MIN_M or value.max > SHELF_WIDTH_MAX_M:
            raise ValueError(
                f"must lie within {SHELF_WIDTH_MIN_M}-{SHELF_WIDTH_MAX_M} m (got {value.min}-{value.max})"
            )
        return value


class PerceptionConfig(StrictModel):
    """Where the Perceive step gets the scene state."""

    # ``ground_truth``: the simulator's object poses; ``vision``: SIFT on the top and side
    # cameras (perception/, executive/cell/vision.py).
    source: Literal["ground_truth", "vision"] = "ground_truth"


# ---------------------------------------------------------------------------------------
# The stow-order service (executive/wms, docs/wms.md)


class WmsConfig(StrictModel):
    """How ``executive serve`` offers the cell to a warehouse management system over zenoh."""

    # Where the service listens (zenoh locators); the documented default the client also uses.
    endpoints: list[ZenohEndpoint] = Field(default=["tcp/127.0.0.1:7450"], min_length=1)
    # The keys live under KEY_PREFIX/CELL_ID/wms/v1/... (docs/wms.md).
    key_prefix: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:\-]+(/[A-Za-z0-9_.:\-]+)*$")] = "stow"
    # A zenoh JSON5 configuration (zenoh's own format: access_control, transport/auth) the
    # service's session starts from, relative to the cell file; None: no access control.
    zenoh_config: str | None = None
    # The order journal (SQLite, WAL mode), relative to the working folder; None:
    # out/wms/CELL_ID.sqlite3.
    journal_path: str | None = None
    heartbeat_period_s: Annotated[float, Field(gt=0, le=60)] = 1.0  # state heartbeat period, s
    max_payload_bytes: Annotated[int, Field(ge=1024, le=16 * 1024 * 1024)] = 64 * 1024  # larger: rejected
    # How many times an order interrupted by a restart is queued again (0: it fails
    # ``interrupted_by_restart``).
    interrupted_retries: Annotated[int, Field(ge=0, le=10)] = 0


# ---------------------------------------------------------------------------------------
# The cell


class CellConfig(StrictModel):
    """One stowing cell: fixtures, objects, cameras, skills and how success is judged."""

    cell_id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:\-]+$")]  # names the cell in reports and keys
    description: str = ""  # free text for people
    seed: Annotated[int, Field(ge=0, lt=2**32)] = 0  # default scene seed
    backend: Backend = SimBackend(kind="sim")  # what serves the robot and cameras: sim or zenoh
    robot: RobotConfig = RobotConfig()  # the arm and its limits
    table: TableConfig = TableConfig()  # the table the item lies on
    shelf: ShelfConfig  # the shelf the item is stowed into
    shelf_objects: ShelfObjectsConfig  # the objects leaning in the shelf at start
    table_item: TableItemConfig  # the item to stow
    cameras: list[CameraConfig] = Field(min_length=1)  # the cell's cameras
    skills: list[SkillStep] = Field(min_length=1)  # the task: an ordered subset of the skills
    success: SuccessConfig = SuccessConfig()  # when the task counts as done
    planner: PlannerBudget = PlannerBudget()  # how each skill's parameters are searched
    model: ModelConfig = ModelConfig()  # the dynamics models the planner predicts with
    demonstration: str | None = None  # path of the demonstration file the planner's goals come from
    collection: CollectionConfig | None = None  # only for data collection cells
    perception: PerceptionConfig = PerceptionConfig()  # where the scene state comes from
    wms: WmsConfig = WmsConfig()  # the stow-order service (``executive serve``), optional

    @field_validator("skills")
    @classmethod
    def _ordered_subset(cls, value: list[SkillStep]) -> list[SkillStep]:
        names = [step.skill for step in value]
        if len(set(names)) != len(names):
            raise ValueError(f"each skill may appear once (got {names})")
        from skills.registry import skill_names

        known = skill_names()
        order = [known.index(name) for name in names]
        if order != sorted(order):
            raise ValueError(f"skills must keep the order {', '.join(known)} (got {names})")
        return value

    def primitive_limits(self) -> PrimitiveLimits:
        """The thresholds a primitive's checks and verdict read: ``success`` and the table edge."""
        from skills.primitive import PrimitiveLimits

        table = self.table
        return PrimitiveLimits(
            max_tilt_deg=self.success.max_tilt_deg,
            in_shelf_margin_m=self.success.in_shelf_margin_m,
            table_edge_y_m=table.center_xy_in_world_m[1] + table.size_m[1] / 2,
        )

    @model_validator(mode="after")
    def _collection_counts(self) -> CellConfig:
        if self.collection is not None:
            count = self.collection.shelf_object_count
            listed = len(self.shelf_objects.objects)
            if count.min < MIN_SHELF_OBJECTS or count.max > listed:
                raise ValueError(
                    f"collection.shelf_object_count: must lie within {MIN_SHELF_OBJECTS}-{listed} "
                    f"(the listed shelf objects), got {count.min}-{count.max}"
                )
        return self

    @model_validator(mode="after")
    def _simulated_cameras_are_ideal(self) -> CellConfig:
        # The simulator renders ideal pinhole images from fov_y_deg; a calibration it cannot
        # render would make perception's camera model disagree with its own images.
        if self.backend.kind == "sim":
            for index, camera in enumerate(self.cameras):
                for field_name in ("intrinsics", "distortion"):
                    if getattr(camera, field_name) is not None:
                        raise ValueError(
                            f"cameras[{index}].{field_name}: the simulator renders ideal cameras "
                            "from fov_y_deg; calibrated intrinsics/distortion are for real cameras"
                        )
        return self

    @field_validator("cameras")
    @classmethod
    def _unique_cameras(cls, value: list[CameraConfig]) -> list[CameraConfig]:
        names = [camera.name for camera in value]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique (got {names})")
        return value
