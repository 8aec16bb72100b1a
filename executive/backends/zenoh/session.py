"""A cell whose robot is served over zenoh, as a :class:`~executive.backends.session.CellSession`.

:class:`ZenohSession` connects to the cell's driver (``backend.endpoints``, as a client that
never listens), checks it answers ``info`` within the timeout, sets up the scene of the seed
asked for (``reset`` on a simulated driver, unless its scene is already that seed's, fresh),
then declares the executive's liveliness token. A cell whose objects were replaced (a stow
order's item and bin contents: ``cell.exact_objects``) has every reset carry them, so the
simulated driver spawns those objects (its own cell's rules check them). It hands out a
:class:`~executive.backends.zenoh.robot.ZenohRobot`, no cameras yet, and, where the driver is
simulated, the driver's true scene as ``ground_truth`` (and as ``perceive`` for
``perception.source: ground_truth``). Snapshots are refused: a real arm cannot restore.
With a lockstep driver, a scene (and a robot state) read stays exact until the next command
that may change the driver, and is reused until then (the guards read it every tick).

Only the composition root (:func:`executive.cell.open.open_cell`) builds one. This process
never imports robosuite or mujoco: the simulator, where there is one, is in the driver's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping

from executive.backends.session import (
    ManifestEntry,
    SceneError,
    SnapshotUnsupportedError,
    UnsupportedCellError,
)
from executive.backends.zenoh.camera import RemoteCamera
from executive.backends.zenoh.protocol import (
    COMMAND_TIMEOUT_S,
    RESET_TIMEOUT_S,
    InfoRequest,
    ResetRequest,
    SceneRequest,
    camera_from_message,
    manifest_from_message,
    objects_to_message,
    robot_state_from_message,
    scene_from_message,
)
from executive.backends.zenoh.robot import ZenohRobot
from executive.backends.zenoh.transport import (
    DriverClient,
    DriverError,
    DriverLostError,
    DriverUnavailableError,
)
from executive.config.loading import LoadedCell
from perception.camera import Camera
from skills.scene import SceneState

log = logging.getLogger(__name__)


class ZenohSession:
    """A cell on a zenoh robot driver (see the module docstring).

    Args:
        cell: A validated cell with ``backend.kind: zenoh``.
        seed: The first scene's seed (the cell's own when None); set up on a simulated
            driver only.
        client: An open :class:`DriverClient` (tests); one is opened on the cell's
            endpoints when None.

    Raises:
        DriverUnavailableError: No driver answers at the endpoints within the timeout.
        UnsupportedCellError: The cell needs what the driver cannot give (ground truth
            from a real arm).
        SceneError: The simulated driver could not set up the seed's scene.
    """

    def __init__(self, cell: LoadedCell, seed: int | None = None, *, client: DriverClient | None = None):
        backend = cell.config.backend
        if backend.kind != "zenoh":
            raise ValueError(f"backend.kind is {backend.kind!r}; ZenohSession needs 'zenoh'")
        self.cell = cell
        self.cameras: Mapping[str, Camera] = {}
        self.perceiver: Callable[[], SceneState] | None = None  # vision, composed by open_cell
        self._last_perceived: SceneState | None = None
        self.simulator = None  # the simulator, if any, lives in the driver's process
        self._client = (
            client
            if client is not None
            else DriverClient(
                backend.endpoints,
                backend.key_prefix,
                stall_timeout_s=backend.stall_timeout_s,
                multicast_scouting=backend.multicast_scouting,
                hint=f"start the driver with `executive robot-server {cell.path} --sim` (a real arm: --kortex HOST)",
            )
        )
        self._notes: list[str] = []
        self._last_scene: SceneState | None = None
        self._scene_generation = -1
        self._lockstep = False
        self.tick_period_s: float | None = None
        self._stale_note: str | None = None
        try:
            self._open(cell.config.seed if seed is None else seed)
        except BaseException:
            self._client.close()
            raise

    def _open(self, seed: int) -> None:
        # The driver declares its token once it answers: wait for it (history delivers it at
        # once where it is up), then ask; a driver without a token still gets its question.
        token = self._client.wait_for_driver(COMMAND_TIMEOUT_S)
        try:
            info = self._client.call("info", InfoRequest(protocol=1))
        except DriverLostError as error:
            raise DriverUnavailableError(
                f"backend: no robot driver answers on {self._client.where()} "
                f"({str(error).removeprefix('robot driver lost: ').split(' (')[0]}"
                f"{'' if token else f'; no driver liveliness token within {COMMAND_TIMEOUT_S:g} s'}); "
                f"{self._client.hint}"
            ) from None
        except DriverError as error:
            raise DriverUnavailableError(
                f"backend: the robot driver at {self._client.where()} refused info: {error}"
            ) from None
        self.driver = info.driver
        self.clock = info.clock
        self.simulated = info.simulated
        if not info.simulated and self.cell.config.perception.source == "ground_truth":
            raise UnsupportedCellError(
                f"perception.source: 'ground_truth' needs a simulated driver; {info.driver} at "
                f"{self._client.where()} has no ground truth (use perception.source: vision)"
            )
        self.cameras = {
            message.name: RemoteCamera(self._client, message.name, camera_from_message(message))
            for message in info.cameras
        }
        if self.cell.config.perception.source == "vision" and not self.cameras:
            raise UnsupportedCellError(
                f"perception.source: 'vision' needs camera frames, and {info.driver} at "
                f"{self._client.where()} serves no cameras (a simulated driver renders them for a vision cell)"
            )
        self.ground_truth: Callable[[], SceneState] | None = self._ground_truth if info.simulated else None
        self._manifest = manifest_from_message(info.manifest)
        self._seed = info.seed
        self._notes = list(info.notes)
        self._lockstep = info.clock == "lockstep"
        # A wall-clock arm: tick once per control period (a period unknown: 20 ms).
        self.tick_period_s = None if self._lockstep else (info.control_period_s or 0.02)
        self.robot = self._robot(info.home_posture_rad, info.robot)
        try:
            # A fresh scene of this seed is what an in-process open builds: keep it (a driver's
            # scene with other objects is never fresh; this cell's own objects: always reset).
            exact = self.cell.exact_objects is not None
            if info.simulated and (exact or info.seed != seed or not info.fresh):
                self._reset(seed, rebuild=True)
            if info.simulated:
                self._last_scene = self._driver_scene()
        except DriverLostError as error:
            raise DriverUnavailableError(f"backend: {error}") from None
        self._client.announce()
        log.info("robot driver %s (%s clock) at %s", info.driver, info.clock, self._client.where())

    # -- CellSession -----------------------------------------------------------------------

    @property
    def seed(self) -> int:
        return self._seed if self._seed is not None else self.cell.config.seed

    @property
    def manifest(self) -> tuple[ManifestEntry, ...]:
        return self._manifest

    def perceive(self) -> SceneState:
        """The scene from ``perception.source``: vision through the driver's camera frames
        (:attr:`perceiver`, composed by ``open_cell``), or the simulated driver's true scene.

        Raises:
            RuntimeError: The driver is lost (a perception failure to the tree).
        """
        if self.perceiver is not None:
            self._last_perceived = self.perceiver()
            return self._last_perceived
        return self._driver_scene()

    def _driver_scene(self) -> SceneState:
        """The simulated driver's true scene (cached in lockstep until the driver may change)."""
        if not self.simulated:
            raise UnsupportedCellError("this driver has no ground truth: perception over zenoh needs vision")
        generation = self._client.generation
        if self._lockstep and self._last_scene is not None and self._scene_generation == generation:
            if self._client.lost is not None:
                raise DriverLostError(self._client.lost)
            return self._last_scene  # lockstep: nothing moved since it was read
        scene = self._client.call("scene", SceneRequest(protocol=1)).scene
        self._last_scene = scene_from_message(scene)
        self._scene_generation = generation
        return self._last_scene

    def monitor_scene(self) -> SceneState:
        """The scene for the every-tick guards: the simulated driver's true one (the last one
        received once the driver is lost); on a real driver, the last perceived scene."""
        if not self.simulated:
            if self._last_perceived is None:
                self._last_perceived = self.perceive()
            return self._last_perceived
        try:
            return self._driver_scene()
        except DriverLostError:
            if self._last_scene is None:
                raise
            return self._last_scene

    def _ground_truth(self) -> SceneState:
        """The simulated driver's true scene; once it is lost, the last one received (and
        :meth:`scene_notes` says so)."""
        try:
            return self._driver_scene()
        except DriverLostError as error:
            if self._last_scene is None:
                raise
            self._stale_note = (
                f"scene: the last one the driver sent (robot time {self._last_scene.time_s:.2f} s), "
                f"because {error}"
            )
            return self._last_scene

    def scene_notes(self) -> list[str]:
        notes = list(self._notes)
        if self._stale_note is not None:
            notes.append(self._stale_note)
        return notes

    def reset(self, seed: int) -> None:
        """The scene of ``seed`` on the simulated driver; a new :attr:`robot` afterwards.

        Raises:
            UnsupportedCellError: The driver is not simulated.
            SceneError: The driver could not set up the scene.
        """
        self._reset(seed, rebuild=False)

    def _reset(self, seed: int, *, rebuild: bool) -> None:
        """``rebuild``: as an in-process open builds the seed's scene (the first seed), else as
        an in-process reset does (the seeds after it), so runs match the in-process ones."""
        if not self.simulated:
            raise UnsupportedCellError(f"{self.driver} cannot set up scenes (reset needs a simulated driver)")
        exact = self.cell.exact_objects
        request = ResetRequest(
            protocol=1,
            seed=seed,
            rebuild=rebuild,
            objects=None if exact is None else objects_to_message(exact),
        )
        try:
            result = self._client.call("reset", request, timeout_s=RESET_TIMEOUT_S)
        except DriverError as error:
            if error.type == "reset_failed":
                raise SceneError(error.description) from None
            raise
        self._seed = result.seed
        self._manifest = manifest_from_message(result.manifest)
        self._notes = list(result.notes)
        self._stale_note = None
        self.robot = self._robot(result.home_posture_rad, result.robot)
        self._last_scene = None
        self._last_perceived = None
        self._last_scene = self._driver_scene()

    def _robot(self, home_posture_rad, state) -> ZenohRobot:
        return ZenohRobot(
            self._client, home_posture_rad, robot_state_from_message(state), cache_reads=self._lockstep
        )

    def snapshot(self):
        raise SnapshotUnsupportedError(
            "the zenoh backend cannot save the physical state (a real arm cannot restore)"
        )

    def restore(self, state) -> None:
        raise SnapshotUnsupportedError("the zenoh backend cannot restore a physical state")

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> ZenohSession:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
