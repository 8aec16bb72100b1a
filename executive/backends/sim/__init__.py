"""The simulated cell (robosuite + MuJoCo).

Importing this package chooses headless rendering: ``MUJOCO_GL`` defaults to ``egl``
(Debian ``libegl1`` + ``libgl1-mesa-dri``); set ``MUJOCO_GL=osmesa`` to use OSMesa instead.
"""

import logging
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
# NB: robosuite logs warnings at import about optional extras this project does not use
# (private macros, robosuite_models, GR1 whole-body IK) and resets its logger's level while
# importing; a filter survives that, a level does not.
logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= logging.ERROR)
