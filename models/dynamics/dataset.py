"""The on-disk format of dynamics data (HDF5) and its validating loader.

One file ``episodes.h5`` per dataset folder, one group per episode ``ep_000123``.

Root attributes: ``format_version`` (:data:`FORMAT_VERSION`), ``skill``, ``seed``, ``cell``,
``particles_per_object``, ``gripper_particles``, ``near_heuristic_fraction`` (the share of
episodes drawn near the heuristic; absent in older files, meaning 0) and
``near_heuristic_spread`` (how far from it: ``band`` or ``wide``, see
:mod:`executive.collect`; absent in older files, meaning ``wide``).

Episode group attributes: ``index``, ``status`` (``ok`` or ``skipped``), ``reason`` (why
skipped, else ""), ``complete`` (set last: a group without it is an interrupted write and is
dropped on resume), ``cell_seed``, ``shelf_width_m``, ``parameter_names`` and ``parameters``
(physical units), ``object_catalog_keys`` (what each object is: a catalog key or
``random_box``), ``parameter_source`` (``uniform`` or ``near_heuristic``; absent in older
files, meaning uniform), ``labels`` (the key-pose label of each frame; frame 0 is ``start``),
``execution_state`` (how the skill's execution ended: random parameters often end early,
and the frames up to there are still valid dynamics), ``traceback`` (simulator errors).

Episode datasets (only for ``ok`` episodes; T frames, M dynamic objects, P particles per
object, F fixtures, G gripper particles; float32, metres, world frame):

- ``object_particles`` (T, M, P, 3) and ``object_poses`` (T, M, 7: position, quaternion wxyz)
- ``object_local_particles`` (M, P, 3): each particle's offset from its object's centre
- ``object_sizes`` (M, 3), ``object_is_item`` (M,) bool, ``object_mass_kg`` (M,)
- ``fixture_particles`` (F, P, 3): the static table top and shelf parts (they never move)
- ``fixture_boxes`` (F, 10): each fixture's box (position, quaternion wxyz, full size), from
  which :func:`models.dynamics.particles.fixture_grid_m` builds the fixtures' fixed grid
- ``gripper_particles`` (T, G, 3), ``gripper_poses`` (T, 7), ``fingerpad_distance_m`` (T,)
- ``planned_gripper_poses`` (T, 7): the key pose the gripper was sent towards next from each
  frame (the last frame repeats its own pose)
- ``time_s`` (T,): robot time of each frame from the skill's start

Split: fixed by episode index, 80/10/10: ``index % 10`` in 0-7 train, 8 validation, 9 test.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import h5py
import numpy as np

FORMAT_VERSION = 2  # 2: object masses, catalog keys and fixture boxes
FILE_NAME = "episodes.h5"
FRAME_DATASETS = {
    "object_particles": 4,
    "object_poses": 3,
    "gripper_particles": 3,
    "gripper_poses": 2,
    "fingerpad_distance_m": 1,
    "planned_gripper_poses": 2,
    "time_s": 1,
}
STATIC_DATASETS = {
    "object_local_particles": 3,
    "object_sizes": 2,
    "object_is_item": 1,
    "object_mass_kg": 1,
    "fixture_particles": 3,
    "fixture_boxes": 2,
}

Split = Literal["train", "validation", "test"]


class DatasetError(Exception):
    """A dynamics data file that cannot be used; the message says what and where."""


def split_of(index: int) -> Split:
    """The fixed split of episode ``index``."""
    remainder = index % 10
    return "train" if remainder < 8 else ("validation" if remainder == 8 else "test")


@dataclass(frozen=True)
class Episode:
    """One recorded execution of a primitive (arrays as described in the module docstring)."""

    index: int
    cell_seed: int
    shelf_width_m: float
    parameter_names: tuple[str, ...]
    parameters: np.ndarray
    labels: tuple[str, ...]
    object_particles: np.ndarray
    object_poses: np.ndarray
    object_local_particles: np.ndarray
    object_sizes: np.ndarray
    object_is_item: np.ndarray
    object_mass_kg: np.ndarray
    object_catalog_keys: tuple[str, ...]
    fixture_particles: np.ndarray
    fixture_boxes: np.ndarray
    gripper_particles: np.ndarray
    gripper_poses: np.ndarray
    fingerpad_distance_m: np.ndarray
    planned_gripper_poses: np.ndarray
    time_s: np.ndarray

    @property
    def frames(self) -> int:
        """Number of recorded frames T."""
        return int(self.object_particles.shape[0])


@dataclass(frozen=True)
class Skipped:
    """An episode that was not recorded, and why."""

    index: int
    reason: str


ROOT_DEFAULTS = {
    "near_heuristic_fraction": 0.0,
    "near_heuristic_spread": "wide",
}  # root attributes that older files lack


def open_for_writing(
    folder: Path,
    *,
    skill: str,
    seed: int,
    cell: str,
    particles_per_object: int,
    gripper_particles: int,
    near_heuristic_fraction: float = 0.0,
    near_heuristic_spread: str = "band",
) -> h5py.File:
    """Opens (creating or resuming) a dataset file; drops interrupted episode groups.

    Raises:
        DatasetError: An existing file was made with other settings, or is not a readable
            dataset (corrupt, truncated: left as it is).
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / FILE_NAME
    try:
        handle = h5py.File(path, "a")
    except OSError as error:
        raise DatasetError(
            f"{path}: not a readable HDF5 file ({error}); move it away or use another --out"
        ) from None
    wanted = {
        "format_version": FORMAT_VERSION,
        "skill": skill,
        "seed": seed,
        "cell": cell,
        "particles_per_object": particles_per_object,
        "gripper_particles": gripper_particles,
        "near_heuristic_fraction": float(near_heuristic_fraction),
        "near_heuristic_spread": near_heuristic_spread,
    }
    try:
        _resume(path, handle, wanted)
    except DatasetError:
        handle.close()
        raise
    except (KeyError, OSError, RuntimeError, TypeError, ValueError) as error:
        handle.close()
        raise DatasetError(f"{path}: unreadable ({error}); move it away or use another --out") from None
    return handle


def _resume(path: Path, handle: h5py.File, wanted: dict) -> None:
    """Checks an existing file's settings (or writes a new one's) and drops interrupted groups."""
    if "format_version" in handle.attrs:
        for key, value in wanted.items():
            if key == "near_heuristic_spread" and wanted["near_heuristic_fraction"] == 0:
                continue  # no episode is drawn near the heuristic: the spread is moot
            found = handle.attrs.get(key, ROOT_DEFAULTS.get(key))
            found = found.decode() if isinstance(found, bytes) else found
            if not (np.ndim(found) == 0 and found == value):
                raise DatasetError(
                    f"{path}: was collected with {key}={found!r}, not {value!r}; use another --out"
                )
    else:
        handle.attrs.update(wanted)
    for name in list(handle.keys()):
        if not handle[name].attrs.get("complete", False):
            del handle[name]


def completed_indices(handle: h5py.File) -> set[int]:
    """Indices of episodes already written completely (recorded or skipped).

    Raises:
        DatasetError: A complete group without its index.
    """
    try:
        return {int(group.attrs["index"]) for group in handle.values() if group.attrs.get("complete", False)}
    except (KeyError, OSError, RuntimeError, TypeError, ValueError) as error:
        raise DatasetError(f"{handle.filename}: an episode without a readable index ({error})") from None


def write_episode(handle: h5py.File, record: dict) -> None:
    """Writes one episode (``record`` from the collector) and marks it complete last."""
    group = handle.create_group(f"ep_{record['index']:06d}")
    for key in ("index", "status", "reason", "cell_seed", "shelf_width_m"):
        group.attrs[key] = record[key]
    for key in ("execution_state", "traceback", "parameter_source"):
        if key in record:
            group.attrs[key] = record[key]
    group.attrs["parameter_names"] = list(record["parameter_names"])
    group.attrs["parameters"] = np.asarray(record["parameters"], dtype=np.float64)
    if record["status"] == "ok":
        group.attrs["labels"] = list(record["labels"])
        group.attrs["object_catalog_keys"] = list(record["object_catalog_keys"])
        for name in (*FRAME_DATASETS, *STATIC_DATASETS):
            value = np.asarray(record[name])
            group.create_dataset(
                name, data=value.astype(np.float32) if value.dtype.kind == "f" else value, compression="gzip"
            )
    handle.flush()
    group.attrs["complete"] = True
    handle.flush()


def _check_shapes(path: Path, name: str, group: h5py.Group) -> None:
    for dataset, rank in {**FRAME_DATASETS, **STATIC_DATASETS}.items():
        if dataset not in group:
            raise DatasetError(f"{path}: {name}: missing dataset {dataset!r}")
        if group[dataset].ndim != rank:
            raise DatasetError(
                f"{path}: {name}/{dataset}: expected {rank} dimensions, found {group[dataset].ndim}"
            )
    frames = group["object_particles"].shape[0]
    for dataset in FRAME_DATASETS:
        if group[dataset].shape[0] != frames:
            raise DatasetError(
                f"{path}: {name}/{dataset}: {group[dataset].shape[0]} frames, object_particles has {frames}"
            )
    objects = group["object_particles"].shape[1]
    if any(
        group[name].shape[0] != objects for name in ("object_sizes", "object_is_item", "object_mass_kg")
    ) or (group["object_poses"].shape[1] != objects):
        raise DatasetError(f"{path}: {name}: object count differs between datasets")
    if group["fixture_boxes"].shape[1:] != (10,):
        raise DatasetError(
            f"{path}: {name}/fixture_boxes: expected (F, 10), found {group['fixture_boxes'].shape}"
        )
    if len(group.attrs["labels"]) != frames:
        raise DatasetError(f"{path}: {name}: {len(group.attrs['labels'])} labels for {frames} frames")
    if frames < 2:
        raise DatasetError(f"{path}: {name}: fewer than 2 frames")


def _attribute(value):
    return value.decode() if isinstance(value, bytes) else value


def _check_root(path: Path, handle: h5py.File, skill: str | None) -> dict:
    """The root attributes of an open dataset file, after checking its version and skill."""
    version = handle.attrs.get("format_version")
    if version is None:
        raise DatasetError(f"{path}: no format_version attribute: not a dynamics dataset")
    if not (isinstance(version, (int, np.integer)) and not isinstance(version, (bool, np.bool_))):
        raise DatasetError(f"{path}: format_version {_attribute(version)!r} is not a whole number")
    if int(version) != FORMAT_VERSION:
        raise DatasetError(f"{path}: format_version {int(version)}, this build reads {FORMAT_VERSION}")
    attributes = {key: _attribute(value) for key, value in handle.attrs.items()}
    if skill is not None and attributes.get("skill") != skill:
        raise DatasetError(
            f"{path}: recorded for skill {attributes.get('skill')!r}, not {skill!r}; give a {skill} dataset"
        )
    return attributes


def _open(path: Path) -> h5py.File:
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise DatasetError(f"{path}: not a readable HDF5 file ({error})") from None


def dataset_attributes(folder: str | Path, *, skill: str | None = None) -> dict:
    """The root attributes of a dataset folder, checked as :func:`load_dataset` checks them
    (episodes not read: a cheap check before a verb writes anything).

    Raises:
        DatasetError: Missing or unreadable file, wrong format version, or (``skill`` given)
            recorded for another skill.
    """
    path = Path(folder) / FILE_NAME
    with _open(path) as handle:
        return _check_root(path, handle, skill)


def _episode_attributes(path: Path, name: str, group: h5py.Group, keys: tuple[str, ...]) -> dict:
    missing = [key for key in keys if key not in group.attrs]
    if missing:
        raise DatasetError(f"{path}: {name}: missing attribute {missing[0]!r}")
    return {key: _attribute(group.attrs[key]) for key in keys}


def load_dataset(
    folder: str | Path, split: Split | None = None, *, skill: str | None = None
) -> tuple[dict, list[Episode], list[Skipped]]:
    """Loads and validates a dataset folder.

    Args:
        folder: The folder ``executive collect --out`` wrote.
        split: Only episodes of this split (all when None).
        skill: Refuse a dataset recorded for another skill (when given).

    Returns:
        (root attributes, recorded episodes sorted by index, skipped episodes).

    Raises:
        DatasetError: Missing, corrupt, wrong-version, another skill's or inconsistent file
            (one clear line).
    """
    path = Path(folder) / FILE_NAME
    handle = _open(path)
    with handle:
        attributes = _check_root(path, handle, skill)
        episodes, skipped = [], []
        try:
            names = sorted(handle.keys())
        except (KeyError, OSError, RuntimeError) as error:
            raise DatasetError(f"{path}: unreadable ({error})") from None
        for name in names:
            try:
                episode = _read_episode(path, name, handle[name], split)
            except (KeyError, OSError, RuntimeError, TypeError, ValueError) as error:
                raise DatasetError(f"{path}: {name}: unreadable ({error})") from None
            if isinstance(episode, Skipped):
                skipped.append(episode)
            elif episode is not None:
                episodes.append(episode)
    return attributes, episodes, skipped


def _read_episode(path: Path, name: str, group, split: Split | None) -> Episode | Skipped | None:
    """One episode group: the episode, its skip, or None (incomplete, or of another split)."""
    if not isinstance(group, h5py.Group):
        raise DatasetError(f"{path}: {name}: not an episode group")
    if not group.attrs.get("complete", False):
        return None
    index = int(_episode_attributes(path, name, group, ("index",))["index"])
    if split is not None and split_of(index) != split:
        return None
    status = _episode_attributes(path, name, group, ("status",))["status"]
    if status != "ok":
        return Skipped(index=index, reason=str(_episode_attributes(path, name, group, ("reason",))["reason"]))
    attrs = _episode_attributes(
        path,
        name,
        group,
        ("cell_seed", "shelf_width_m", "parameter_names", "parameters", "labels", "object_catalog_keys"),
    )
    _check_shapes(path, name, group)
    arrays = {dataset: group[dataset][()] for dataset in (*FRAME_DATASETS, *STATIC_DATASETS)}
    return Episode(
        index=index,
        cell_seed=int(attrs["cell_seed"]),
        shelf_width_m=float(attrs["shelf_width_m"]),
        parameter_names=tuple(str(_attribute(n)) for n in attrs["parameter_names"]),
        parameters=np.asarray(attrs["parameters"]),
        labels=tuple(str(_attribute(label)) for label in attrs["labels"]),
        object_catalog_keys=tuple(str(_attribute(key)) for key in attrs["object_catalog_keys"]),
        **arrays,
    )
