"""The robosuite environment of a stowing cell: Kinova3 + Robotiq85, table, shelf, objects.

Defining :class:`StowingCellEnv` registers it with robosuite (``robosuite.make`` finds it by
name), but the project builds it through :class:`executive.backends.sim.cell.SimCell`, which
owns seeds, settling and state access. The env itself only turns a :class:`CellLayout` and
a :class:`~executive.backends.sim.scene_sampling.SceneSample` into a MuJoCo model and puts
the objects at their sampled poses on every reset.

For people who use robosuite directly, ``robosuite.make("StowingCellEnv",
cell="cell_configs/shelf_035.yaml", seed=0, robots="Kinova3")`` reads the cell file and
samples the scene of ``seed`` itself. That env is robosuite's own: its actions are the
cell's absolute world-frame OSC targets ``[x, y, z, rotation vector (3), gripper]`` (see
:func:`arm_controller_config`), its reward is 0, and its objects start at their sampled
poses, not settled (settling is :class:`~executive.backends.sim.cell.SimCell`'s). The cell's
arm is a Kinova3 with a Robotiq85: any other ``robots`` is refused.

Lifecycle: ``__init__`` builds the model for the given sample; ``set_scene(sample)`` then
``reset()`` moves to another sample (a rebuild only if :meth:`SceneSample.structure_key`
changed, else a pose-only reset).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.objects import CompositeObject
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import CustomMaterial

from executive.backends.sim.scene_sampling import ObjectSpec, SceneSample, sample_scene
from executive.backends.sim.textures import GRID_LAYOUT, GRID_SIZE, texture_file
from executive.config.loading import load_cell
from executive.config.schema import CameraConfig, CellConfig
from skills.geometry.rotations import matrix_to_quaternion, rotation_about

SHELF_BODY_NAME = "shelf"
ROBOT_NAME = "Kinova3"
GRIPPER_NAME = "Robotiq85Gripper"


@dataclass(frozen=True)
class CellLayout:
    """The fixed part of the cell (what does not change between seeds).

    Attributes:
        config: The cell config the layout comes from.
    """

    config: CellConfig


def arm_controller_config(config: CellConfig) -> dict:
    """robosuite's Kinova3 OSC_POSE controller, taking absolute world-frame targets.

    Actions are ``[x, y, z, rotation vector (3), gripper]`` in the world frame; the skill
    executor moves the target smoothly, so no robosuite interpolator is used. ``kp`` comes
    from the cell (a higher stiffness keeps a held item from sagging onto the shelf board).
    """
    controller = load_composite_controller_config(robot=ROBOT_NAME)
    arm = controller["body_parts"]["right"]
    arm["input_type"] = "absolute"
    arm["input_ref_frame"] = "world"
    arm["kp"] = config.backend.osc_kp if config.backend.kind == "sim" else arm["kp"]
    arm["output_max"] = [10.0] * 3 + [10.0] * 3  # absolute targets: no per-step clipping
    arm["output_min"] = [-10.0] * 3 + [-10.0] * 3
    arm["input_max"] = 10.0
    arm["input_min"] = -10.0
    return controller


def camera_quaternion_wxyz(position_m: np.ndarray, look_at_m: np.ndarray) -> np.ndarray:
    """MuJoCo camera orientation that looks from ``position_m`` at ``look_at_m``.

    MuJoCo cameras look along their -z axis with +y up in the image. The image's up is
    world +z projected, or world +x when looking straight down.
    """
    forward = np.asarray(look_at_m, float) - np.asarray(position_m, float)
    forward /= np.linalg.norm(forward)
    reference_up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, reference_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation = np.stack([right, up, -forward], axis=1)
    return matrix_to_quaternion(rotation)


def _composite(spec: ObjectSpec, *, joints: str | None) -> CompositeObject:
    geom_types, geom_sizes, geom_locations, geom_quats = [], [], [], []
    for part in spec.parts:
        if part.shape == "box":
            geom_types.append("box")
            geom_sizes.append([v / 2 for v in part.size_m])
            geom_quats.append([1, 0, 0, 0])
        else:
            geom_types.append("cylinder")
            geom_sizes.append([part.radius_m, part.length_m / 2])
            # MuJoCo cylinders run along their z axis: turn z onto the part's axis.
            turn = {
                "x": rotation_about("y", math.pi / 2),
                "y": rotation_about("x", -math.pi / 2),
                "z": np.eye(3),
            }
            geom_quats.append(list(matrix_to_quaternion(turn[part.axis])))
        geom_locations.append(list(part.center_m))
    # Every visual geom wears the object's own cube texture (for the perception pipeline's
    # SIFT matching); white rgba so the texture shows its own colours. Visual only.
    material = CustomMaterial(
        texture=str(texture_file(spec.texture_key, tuple(spec.rgba[:3]), spec.texture_size_m)),
        tex_name=f"{spec.name}_texture",
        mat_name=f"{spec.name}_material",
        tex_attrib={
            "type": "cube",
            "gridsize": f"{GRID_SIZE[0]} {GRID_SIZE[1]}",
            "gridlayout": GRID_LAYOUT,
        },
        mat_attrib={"specular": "0.1", "shininess": "0.1"},
    )
    composite = CompositeObject(
        name=spec.name,
        total_size=[v / 2 for v in spec.size_m],
        geom_types=geom_types,
        geom_sizes=geom_sizes,
        geom_locations=geom_locations,
        geom_quats=geom_quats,
        geom_names=[f"part{index}" for index in range(len(spec.parts))],
        geom_rgbas=[[1.0, 1.0, 1.0, 1.0]] * len(spec.parts),
        geom_materials=[material.name] * len(spec.parts),
        geom_frictions=[[spec.friction, 0.005, 0.0001]] * len(spec.parts),
        density=spec.density_kg_m3,
        locations_relative_to_center=True,
        joints=joints,
    )
    composite.append_material(material)
    return composite


def _shelf_fixture(config: CellConfig) -> tuple[CompositeObject, np.ndarray, np.ndarray]:
    """The static shelf (board, side walls, optional back wall) and its body pose."""
    shelf = config.shelf
    wall, board = shelf.wall_thickness_m, shelf.board_thickness_m
    outer_width = shelf.width_m + 2 * wall
    outer_depth = shelf.depth_m + (wall if shelf.back_wall else 0.0)
    # Local frame: the shelf frame (front-centre of the board's top face).
    geoms = [
        ("board", [outer_depth, outer_width, board], [outer_depth / 2, 0.0, -board / 2]),
        (
            "wall_neg_y",
            [outer_depth, wall, shelf.wall_height_m],
            [outer_depth / 2, -(shelf.width_m + wall) / 2, shelf.wall_height_m / 2],
        ),
        (
            "wall_pos_y",
            [outer_depth, wall, shelf.wall_height_m],
            [outer_depth / 2, (shelf.width_m + wall) / 2, shelf.wall_height_m / 2],
        ),
    ]
    if shelf.back_wall:
        geoms.append(
            (
                "back",
                [wall, shelf.width_m, shelf.wall_height_m],
                [shelf.depth_m + wall / 2, 0.0, shelf.wall_height_m / 2],
            )
        )
    low = np.min([np.array(c) - np.array(s) / 2 for _, s, c in geoms], axis=0)
    high = np.max([np.array(c) + np.array(s) / 2 for _, s, c in geoms], axis=0)
    box_center = (low + high) / 2
    fixture = CompositeObject(
        name=SHELF_BODY_NAME,
        total_size=list((high - low) / 2),
        geom_types=["box"] * len(geoms),
        geom_sizes=[[v / 2 for v in size] for _, size, _ in geoms],
        geom_locations=[list(np.array(center) - box_center) for _, _, center in geoms],
        geom_names=[name for name, _, _ in geoms],
        geom_rgbas=[[0.55, 0.42, 0.30, 1.0]] * len(geoms),
        geom_frictions=[[shelf.friction, 0.005, 0.0001]] * len(geoms),
        density=500.0,
        locations_relative_to_center=True,
        joints=None,
    )
    yaw = rotation_about("z", math.radians(shelf.pose.yaw_deg))
    position = np.array(shelf.pose.position_in_world_m) + yaw @ box_center
    return fixture, position, matrix_to_quaternion(yaw)


def check_robots(robots: str | Sequence[str]) -> None:
    """Refuses any arm but the cell's (a Kinova3), in one line.

    Raises:
        ValueError: ``robots`` names another robot, or more than one.
    """
    names = [robots] if isinstance(robots, str) else list(robots)
    if names != [ROBOT_NAME]:
        raise ValueError(f"StowingCellEnv supports robots={ROBOT_NAME!r} only (got {robots!r})")


def layout_and_scene_of(cell: str | Path, seed: int | None) -> tuple[CellLayout, SceneSample]:
    """The layout of the cell file ``cell`` and its scene of ``seed`` (the file's own seed
    when None), for ``robosuite.make``.

    Raises:
        executive.config.loading.ConfigError: The file is missing or invalid.
        executive.backends.session.SceneError: The cell admits no scene for ``seed``.
    """
    loaded = load_cell(cell)
    return CellLayout(config=loaded.config), sample_scene(
        loaded, loaded.config.seed if seed is None else seed
    )


class StowingCellEnv(ManipulationEnv):
    """A stowing cell in robosuite.

    Give either ``layout`` and ``scene`` (how :class:`~executive.backends.sim.cell.SimCell`
    builds it) or ``cell`` and ``seed`` (``robosuite.make``; see the module docstring).

    Args:
        layout: The fixed cell.
        scene: The initial scene to build (its sizes define the model).
        has_offscreen_renderer: Create an offscreen GL context for camera images.
        cell: A cell file to read the layout and the scene from instead.
        seed: With ``cell``: the scene's seed (the file's own when None).
        robots: The arm; only ``"Kinova3"`` (the cell's) is accepted.

    Raises:
        ValueError: Another robot than the Kinova3.
        TypeError: Neither (``layout``, ``scene``) nor ``cell`` given, or both.
    """

    def __init__(
        self,
        layout: CellLayout | None = None,
        scene: SceneSample | None = None,
        *,
        has_offscreen_renderer: bool = False,
        cell: str | Path | None = None,
        seed: int | None = None,
        robots: str | Sequence[str] = ROBOT_NAME,
    ):
        check_robots(robots)
        if cell is not None:
            if layout is not None or scene is not None:
                raise TypeError("StowingCellEnv: give either cell= or layout and scene, not both")
            layout, scene = layout_and_scene_of(cell, seed)
        elif layout is None or scene is None:
            raise TypeError("StowingCellEnv: give cell= (a cell file) or both layout and scene")
        self.layout = layout
        self.scene = scene
        self.objects: dict[str, CompositeObject] = {}
        config = layout.config
        first_camera = config.cameras[0]
        super().__init__(
            robots=ROBOT_NAME,
            gripper_types=GRIPPER_NAME,
            controller_configs=arm_controller_config(config),
            initialization_noise=None,
            use_camera_obs=False,
            has_renderer=False,
            has_offscreen_renderer=has_offscreen_renderer,
            render_camera=first_camera.name,
            control_freq=int(config.backend.control_rate_hz) if config.backend.kind == "sim" else 20,
            horizon=10**9,
            ignore_done=True,
            hard_reset=False,
            camera_names=first_camera.name,
            camera_heights=first_camera.resolution_px[1],
            camera_widths=first_camera.resolution_px[0],
            lite_physics=True,
        )

    # -- robosuite hooks (called by robosuite during __init__ and reset) -----------------

    def reward(self, action=None) -> float:
        """Not used: success is the executive's success check."""
        return 0.0

    def _load_model(self) -> None:
        super()._load_model()
        config = self.layout.config
        table = config.table
        robot_base = np.array([*config.robot.base_xy_in_world_m, 0.0])
        self.robots[0].robot_model.set_base_xpos(robot_base)
        arena = TableArena(
            table_full_size=table.size_m,
            table_friction=(table.friction, 0.005, 0.0001),
            table_offset=(*table.center_xy_in_world_m, table.top_height_m),
        )
        arena.set_origin([0, 0, 0])
        for camera in config.cameras:
            self._add_camera(arena, camera)

        shelf, shelf_position, shelf_quat = _shelf_fixture(config)
        shelf.get_obj().set("pos", " ".join(f"{v:.6f}" for v in shelf_position))
        shelf.get_obj().set("quat", " ".join(f"{v:.6f}" for v in shelf_quat))
        self.objects = {
            placed.spec.name: _composite(placed.spec, joints="default") for placed in self.scene.objects
        }
        self.model = ManipulationTask(
            mujoco_arena=arena,
            mujoco_robots=[robot.robot_model for robot in self.robots],
            mujoco_objects=[shelf, *self.objects.values()],
        )

    @staticmethod
    def _add_camera(arena: TableArena, camera: CameraConfig) -> None:
        quat = camera_quaternion_wxyz(
            np.array(camera.position_in_world_m), np.array(camera.look_at_in_world_m)
        )
        arena.set_camera(
            camera_name=camera.name,
            pos=list(camera.position_in_world_m),
            quat=list(quat),
            camera_attribs={"fovy": f"{camera.fov_y_deg:.4f}"},
        )

    def reset(self):
        if self.hard_reset:
            self._free_render_context()
        return super().reset()

    def _destroy_sim(self) -> None:
        self._free_render_context()
        super()._destroy_sim()

    def _free_render_context(self) -> None:
        # NB: on a hard reset robosuite drops the old sim and leaves its offscreen render
        # context to the garbage collector, whose MjrContext.free() then runs in whatever
        # GL context is current, i.e. the rebuilt model's, and deletes its framebuffers:
        # every later frame comes back stale. Free it now, bound, while it still can be.
        context = getattr(self.sim, "_render_context_offscreen", None) if self.sim is not None else None
        if context is not None and getattr(context.gl_ctx, "_context", None):
            context.gl_ctx.make_current()
            context.con.free()
            context.gl_ctx.free()

    def _setup_references(self) -> None:
        super()._setup_references()
        self.object_body_ids = {
            name: self.sim.model.body_name2id(obj.root_body) for name, obj in self.objects.items()
        }
        self.object_joint_names = {name: obj.joints[0] for name, obj in self.objects.items()}

    def _reset_internal(self) -> None:
        super()._reset_internal()
        for placed in self.scene.objects:
            qpos = np.concatenate([placed.position_in_world_m, placed.quaternion_wxyz_in_world])
            self.sim.data.set_joint_qpos(self.object_joint_names[placed.spec.name], qpos)
            self.sim.data.set_joint_qvel(self.object_joint_names[placed.spec.name], np.zeros(6))

    # -- project API --------------------------------------------------------------------

    def set_scene(self, scene: SceneSample) -> bool:
        """Chooses the scene the next ``reset()`` puts in place.

        Objects keep their MuJoCo model when nothing changed, or when only single-box
        objects changed size or density: those are resized in place (geom sizes, bounding
        volumes, mass, inertia, then ``mj_setConst``), which a test checks against a full
        rebuild. Anything else sets ``hard_reset`` so robosuite rebuilds the model.

        Returns:
            Whether the next reset rebuilds the model.
        """
        old, new = self.scene, scene
        self.scene = scene
        if new.structure_key() == old.structure_key():
            self.hard_reset = False
        elif _resizable(old, new):
            for before, placed in zip(old.objects, new.objects):
                if placed.spec != before.spec:
                    self._resize_box(placed.spec)
            mujoco.mj_setConst(self.sim.model._model, self.sim.data._data)
            self.hard_reset = False
        else:
            self.hard_reset = True
        return self.hard_reset

    def _resize_box(self, spec: ObjectSpec) -> None:
        model = self.sim.model._model
        half = np.array(spec.size_m) / 2
        body = self.object_body_ids[spec.name]
        for geom in np.flatnonzero(model.geom_bodyid == body):
            model.geom_size[geom] = half
            model.geom_rbound[geom] = np.linalg.norm(half)
            model.geom_aabb[geom] = np.concatenate([np.zeros(3), half])
        # NB: the mid-phase collision filter uses each body's bounding-volume hierarchy; a
        # stale one silently drops contacts with the grown part of a box (a push then passes
        # through the item). Both geoms of a box body are the same centred box.
        first, count = model.body_bvhadr[body], model.body_bvhnum[body]
        if first >= 0:
            model.bvh_aabb[first : first + count] = np.concatenate([np.zeros(3), half])
        mass = spec.density_kg_m3 * float(np.prod(spec.size_m))
        x, y, z = spec.size_m
        model.body_mass[body] = mass
        model.body_inertia[body] = mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])


def _resizable(old: SceneSample, new: SceneSample) -> bool:
    """Whether ``new`` differs from ``old`` only in sizes/densities of single-box objects.

    NB: an object of several parts (a composite) whose density alone changed is rebuilt, not
    resized: :meth:`StowingCellEnv._resize_box` gives every geom of a body the box's size."""
    if len(old.objects) != len(new.objects):
        return False
    for before, after in zip(old.objects, new.objects):
        a, b = before.spec, after.spec
        if a == b:
            continue
        if (a.name, a.kind, a.friction, a.rgba) != (b.name, b.kind, b.friction, b.rgba):
            return False
        if not (
            len(a.parts) == len(b.parts) == 1
            and a.parts[0].shape == b.parts[0].shape == "box"
            and a.parts[0].center_m == b.parts[0].center_m == (0.0, 0.0, 0.0)
        ):
            return False
    return True
