"""Checks the installed environment the way ``make setup`` needs it; exits 1 naming a problem.

Run as ``python -m executive.environment_check``. Checks: exactly one OpenCV distribution
and SIFT available; mujoco 3.3.x; robosuite 1.5.2 importable; torch's build; headless GL.

:func:`installation_problem` is the quick part of it that the ``executive`` command runs
before every verb: ``pip install .`` alone installs the declared dependencies but not
robosuite, which ``make setup`` installs with ``--no-deps`` (its declared ``opencv-python``
would clash with the ``opencv-python-headless`` the project uses), after the CPU build of
torch.
"""

from __future__ import annotations

import functools
import importlib.metadata as metadata
import os
import sys
from pathlib import Path

ROBOSUITE_VERSION = "1.5.2"
# OpenCV distributions that ship a ``cv2`` package of their own beside the headless one.
OTHER_OPENCV_DISTRIBUTIONS = ("opencv-python", "opencv-contrib-python", "opencv-contrib-python-headless")
# The shipped dynamics checkpoints, beside the packages in a checkout (executive.config.loading's
# CHECKPOINT_DIR; an installed copy of the packages alone has none).
CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "models" / "checkpoints"


def _installed(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


@functools.cache
def installation_problem() -> str | None:
    """What an installation lacks that ``make setup`` provides, in one line that says to run
    it, or None. Quick (package metadata only; no import of cv2, mujoco or torch).

    Found: robosuite missing or not 1.5.2 (``pip install .`` alone does not install it); a
    second OpenCV distribution beside ``opencv-python-headless`` (what installing robosuite
    with its own dependencies brings); and packages installed without the checkout's shipped
    checkpoints (``pip install .`` copies the code only; ``make setup`` installs the checkout
    in place, ``pip install -e``).
    """
    why = (
        f"run `make setup`: it installs robosuite {ROBOSUITE_VERSION} with --no-deps (its declared "
        "opencv-python would clash with opencv-python-headless) after the pinned CPU build of torch"
    )
    robosuite = _installed("robosuite")
    if robosuite is None:
        return f"robosuite is not installed (`pip install .` alone does not install it); {why}"
    if robosuite != ROBOSUITE_VERSION:
        return f"robosuite {robosuite} is installed; the project needs {ROBOSUITE_VERSION}; {why}"
    clashing = [name for name in OTHER_OPENCV_DISTRIBUTIONS if _installed(name) is not None]
    if clashing:
        return (
            f"{', '.join(clashing)} installed beside opencv-python-headless (their cv2 packages "
            f"overwrite each other's files): uninstall every opencv distribution, then {why}"
        )
    if not any(CHECKPOINT_DIR.glob("*.pt")):
        return (
            f"no shipped checkpoints in {CHECKPOINT_DIR} (`pip install .` copies the packages, not the "
            "checkout's models/checkpoints): run `make setup` in the checkout, which installs it in place "
            "(pip install -e)"
        )
    return None


def problems() -> list[str]:
    found: list[str] = []
    opencv = sorted(
        dist.metadata["Name"]
        for dist in metadata.distributions()
        if (dist.metadata["Name"] or "").lower().startswith("opencv")
    )
    if opencv != ["opencv-python-headless"]:
        found.append(f"expected exactly one OpenCV distribution, opencv-python-headless; found {opencv}")
    try:
        import cv2

        cv2.SIFT_create()
    except Exception as error:  # noqa: BLE001 - any failure means no usable SIFT
        found.append(f"cv2 with SIFT is not usable: {error}")
    mujoco_version = metadata.version("mujoco")
    if not mujoco_version.startswith("3.3."):
        found.append(f"mujoco {mujoco_version} installed; robosuite 1.5.2 needs 3.3.x")
    try:
        robosuite_version = metadata.version("robosuite")
        if robosuite_version != ROBOSUITE_VERSION:
            found.append(f"robosuite {robosuite_version} installed; the project needs {ROBOSUITE_VERSION}")
    except metadata.PackageNotFoundError:
        found.append("robosuite is not installed (make setup installs it with --no-deps)")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco

        context = mujoco.GLContext(64, 64)
        context.make_current()
        context.free()
    except Exception as error:  # noqa: BLE001
        found.append(
            f"headless rendering with MUJOCO_GL={os.environ['MUJOCO_GL']} failed ({error}); "
            "install libegl1 libgl1-mesa-dri (egl) or libosmesa6 and set MUJOCO_GL=osmesa"
        )
    return found


def main() -> int:
    found = problems()
    for line in found:
        print(f"environment: {line}", file=sys.stderr)
    if not found:
        import torch

        from models.dynamics.precision import native_bfloat16

        precision = "bfloat16 (native)" if native_bfloat16() else "float32 (this CPU has no native bfloat16)"
        print(
            f"environment ok: torch {torch.__version__}, mujoco {metadata.version('mujoco')}, "
            f"robosuite {metadata.version('robosuite')}, one cv2 with SIFT, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
            f"planning in {precision}"
        )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
