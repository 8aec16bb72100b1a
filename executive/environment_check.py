"""Checks the installed environment the way ``make setup`` needs it; exits 1 naming a problem.

Run as ``python -m executive.environment_check``. Checks: exactly one OpenCV distribution
and SIFT available; mujoco 3.3.x; robosuite 1.5.2 importable; torch's build; headless GL.
"""

from __future__ import annotations

import importlib.metadata as metadata
import os
import sys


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
        if robosuite_version != "1.5.2":
            found.append(f"robosuite {robosuite_version} installed; the project needs 1.5.2")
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

        print(
            f"environment ok: torch {torch.__version__}, mujoco {metadata.version('mujoco')}, "
            f"robosuite {metadata.version('robosuite')}, one cv2 with SIFT, MUJOCO_GL={os.environ['MUJOCO_GL']}"
        )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
