"""Deterministic surface textures for the simulated objects, so SIFT has something to match.

Every object gets its own cube texture: a PNG laid out as MuJoCo's 3 x 4 cube grid, whose
six faces are distinct procedural patterns (random rectangles, ellipses, lines and fine
noise around the object's colour). The pattern depends only on the object's texture key
(its catalog key, or ``random_box/<scene name>/<nominal size>`` for a random box, which
keeps one texture per slot whatever size the seed draws), never on the scene seed, so
reference images made once by ``executive perception build-db`` keep matching every scene.

MuJoCo stretches each square cube-face cell over its box face, so a 4 x 27 cm face would
show a pattern squashed 7:1, on which SIFT finds next to nothing. Each face's pattern is
therefore drawn at the face's nominal aspect ratio and resized into its square cell: once
MuJoCo stretches it back, its shapes have their drawn proportions again (a random box
redrawn at another size is off by at most its size range, about 25 %).

Files are written once to a cache folder (content named by a hash of the key and the
generator version) and reused; writing the same key twice gives identical bytes. Textures
only change how the visual geoms look: no collision geom, mass or friction depends on them.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

TEXTURE_VERSION = 3  # bump when the generator changes, so cached files are not reused
FACE_SIZE_PX = 256  # side of one cube face in the grid image, px
# MuJoCo's cube grid: 3 rows x 4 columns; R/L = +x/-x, U/D = +y/-y, F/B = +z/-z faces.
GRID_LAYOUT = ".U..LFRB.D.."
GRID_SIZE = (3, 4)  # rows, columns
_CACHE_ENV = "STOWING_TEXTURE_CACHE"


PATTERN_PIXELS_PER_M = 1500.0  # drawing scale of a face pattern before it is fitted into its cell
# Which nominal size axes (object x, y, z) each cell's image columns and rows span, in the
# order of GRID_LAYOUT's letters (+x, -x, +y, -y, +z, -z), as MuJoCo 3.3 maps cube textures
# onto boxes (found by rendering a marked texture; tests/sim checks the references).
_CELL_AXES = {"R": (2, 1), "L": (2, 1), "U": (0, 2), "D": (0, 2), "F": (0, 1), "B": (0, 1)}


def texture_key(kind: str, scene_name: str, nominal_size_m: tuple[float, float, float]) -> str:
    """The key an object's texture is generated from (and its object database key).

    Args:
        kind: Catalog key, or ``random_box``.
        scene_name: The object's scene name (``shelf_0`` .. ``shelf_3``, ``item``).
        nominal_size_m: The size the texture is drawn for (a random box's range midpoint).
    """
    if kind != "random_box":
        return kind
    size_mm = "x".join(f"{round(v * 1000)}" for v in nominal_size_m)
    return f"random_box/{scene_name}/{size_mm}mm"


def _rng(key: str, face_index: int) -> np.random.Generator:
    digest = hashlib.sha256(f"{TEXTURE_VERSION}/{key}/{face_index}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def face_pattern(
    key: str, face_index: int, base_rgb: tuple[float, float, float], extent_m: tuple[float, float]
) -> np.ndarray:
    """One face's pattern: RGB uint8 of shape (FACE_SIZE_PX, FACE_SIZE_PX, 3).

    Shapes at several scales, drawn on a canvas of the face's proportions, then fitted into
    the square cell; the object's colour stays the dominant tone.

    Args:
        key: The texture key (see :func:`texture_key`).
        face_index: 0-5, one distinct pattern per cube face.
        base_rgb: The object's colour, each in 0-1.
        extent_m: The face's nominal extent along the cell's columns and rows, m.
    """
    rng = _rng(key, face_index)
    width = int(np.clip(extent_m[0] * PATTERN_PIXELS_PER_M, 48, 1024))
    height = int(np.clip(extent_m[1] * PATTERN_PIXELS_PER_M, 48, 1024))
    canvas = _draw_pattern(rng, width, height, base_rgb)
    return cv2.resize(canvas, (FACE_SIZE_PX, FACE_SIZE_PX), interpolation=cv2.INTER_AREA)


def _draw_pattern(
    rng: np.random.Generator, width: int, height: int, base_rgb: tuple[float, float, float]
) -> np.ndarray:
    size = 256  # shapes are sized as on a 256 px square, then spread over the canvas
    area_scale = width * height / size**2
    base = np.clip(np.array(base_rgb) * 255.0, 40, 215)
    image = np.empty((height, width, 3), np.uint8)
    image[:] = base.astype(np.uint8)
    for _ in range(int(rng.integers(180, 220) * max(area_scale, 0.3))):
        colour = tuple(int(v) for v in rng.integers(0, 256, size=3))
        kind = rng.integers(0, 3)
        scale = size * float(rng.choice([0.015, 0.03, 0.05, 0.08]))
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        if kind == 0:
            half = (rng.uniform(0.3, 1.0, size=2) * scale).astype(int) + 1
            corner_a = (centre[0] - int(half[0]), centre[1] - int(half[1]))
            corner_b = (centre[0] + int(half[0]), centre[1] + int(half[1]))
            cv2.rectangle(image, corner_a, corner_b, colour, thickness=-1)
        elif kind == 1:
            axes = tuple(int(v) for v in rng.uniform(0.3, 1.0, size=2) * scale + 1)
            angle = float(rng.uniform(0, 180))
            cv2.ellipse(image, centre, axes, angle, 0, 360, colour, thickness=-1)
        else:
            end = (centre[0] + int(rng.normal(0, scale * 2)), centre[1] + int(rng.normal(0, scale * 2)))
            cv2.line(image, centre, end, colour, thickness=int(rng.integers(2, 4)))
    noise = rng.normal(0.0, 12.0, size=(max(2, height // 4), max(2, width // 4), 3))
    noise = cv2.resize(noise, (width, height), interpolation=cv2.INTER_LINEAR)
    return np.clip(image.astype(float) + noise, 0, 255).astype(np.uint8)


def cube_grid_image(
    key: str, base_rgb: tuple[float, float, float], nominal_size_m: tuple[float, float, float]
) -> np.ndarray:
    """The whole cube texture, RGB uint8 of shape (3 * FACE_SIZE_PX, 4 * FACE_SIZE_PX, 3).

    Cells marked ``.`` in :data:`GRID_LAYOUT` are unused and left black.
    """
    rows, columns = GRID_SIZE
    size = FACE_SIZE_PX
    grid = np.zeros((rows * size, columns * size, 3), np.uint8)
    face_index = 0
    for cell, letter in enumerate(GRID_LAYOUT):
        if letter == ".":
            continue
        row, column = divmod(cell, columns)
        columns_axis, rows_axis = _CELL_AXES[letter]
        extent = (nominal_size_m[columns_axis], nominal_size_m[rows_axis])
        grid[row * size : (row + 1) * size, column * size : (column + 1) * size] = face_pattern(
            key, face_index, base_rgb, extent
        )
        face_index += 1
    return grid


def _cache_folder() -> Path:
    folder = Path(os.environ.get(_CACHE_ENV, Path(tempfile.gettempdir()) / "stowing_textures"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def texture_file(
    key: str, base_rgb: tuple[float, float, float], nominal_size_m: tuple[float, float, float]
) -> Path:
    """Path of the cube-grid PNG for ``key`` (written on first use, then reused).

    Args:
        key: The texture key (see :func:`texture_key`).
        base_rgb: The object's colour, each in 0-1.
        nominal_size_m: The object size the faces are drawn for, m.
    """
    signature = (
        f"{TEXTURE_VERSION}/{key}/{np.round(base_rgb, 4).tolist()}/{np.round(nominal_size_m, 4).tolist()}"
    )
    tag = hashlib.sha256(signature.encode()).hexdigest()
    path = _cache_folder() / f"{tag[:16]}.png"
    if not path.exists():
        # Write beside, then rename: parallel workers never read a half-written file.
        partial = path.with_suffix(f".{os.getpid()}.tmp.png")
        cv2.imwrite(
            str(partial), cv2.cvtColor(cube_grid_image(key, base_rgb, nominal_size_m), cv2.COLOR_RGB2BGR)
        )
        os.replace(partial, path)
    return path
