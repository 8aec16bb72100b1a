"""Renders a picture of a simulated cell for the documents (docs/figures/cell_*.png).

Two frames of the cell's first scene, side by side: robosuite's ``sideview`` camera (the
arm, the table with the item, the shelf with its leaning objects) and the cell's own
``side`` camera, the view that perception finds the shelf objects in.

Usage (from the repository root)::

    MUJOCO_GL=egl .venv/bin/python docs/figures/render_cell.py cell_configs/shelf_035.yaml \
        --seed 0 --out docs/figures/cell_shelf_035.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from executive.cell.open import open_cell  # noqa: E402
from executive.config.loading import load_cell  # noqa: E402

OVERVIEW_CAMERA = "sideview"  # robosuite's arena camera beside the table
PANEL_HEIGHT_PX = 480


def _render(simulator, camera_name: str, width: int, height: int) -> np.ndarray:
    # NB: bind the cell's GL context first, as the simulated cell's own render does.
    simulator.env.sim._render_context_offscreen.gl_ctx.make_current()
    return np.ascontiguousarray(
        simulator.env.sim.render(camera_name=camera_name, width=width, height=height)[::-1]
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cell", help="a simulated cell file")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument("--out", required=True, help="PNG file to write")
    args = parser.parse_args()
    cell = load_cell(args.cell)
    with open_cell(cell, args.seed, render=True) as session:
        overview = _render(session.simulator, OVERVIEW_CAMERA, PANEL_HEIGHT_PX * 4 // 3, PANEL_HEIGHT_PX)
        side = session.simulator.render("side")
    side_image = Image.fromarray(side)
    side_image = side_image.resize((side_image.width * PANEL_HEIGHT_PX // side_image.height, PANEL_HEIGHT_PX))
    canvas = Image.new("RGB", (overview.shape[1] + 8 + side_image.width, PANEL_HEIGHT_PX), "white")
    canvas.paste(Image.fromarray(overview), (0, 0))
    canvas.paste(side_image, (overview.shape[1] + 8, 0))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    canvas.save(args.out, optimize=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
