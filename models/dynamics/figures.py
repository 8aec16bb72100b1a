"""Figures of dynamics predictions: true vs predicted particles, top and front views.

Drawn with matplotlib (the Agg backend, no display): one row per episode, one pair of
panels per model: the top (world x against y) and front (world z against y) projections of
the last frame over fixed windows of the cell, in metres, world +y to the left as seen from
the robot; true particles as grey rings, predicted ones as dots in each object's colour,
all on the common basis of 64 recorded points per object
(:func:`models.dynamics.evaluation.predicted_basis`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.dynamics.dataset import Episode
from models.dynamics.evaluation import predicted_basis

PANEL_IN = 2.6  # the side of one panel, inches
DPI = 110
COLOURS = ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange"]  # per object, in order

# Fixed world windows (m) so panels compare: per view, (horizontal axis, vertical axis) as
# (world coordinate index, (low, high)); the horizontal world y runs high to low (+y left).
VIEWS = {
    "top": ((1, (0.45, -0.35)), (0, (-0.45, 0.35))),
    "front": ((1, (0.45, -0.35)), (2, (0.75, 1.55))),
}
AXIS_NAMES = ("x", "y", "z")


@dataclass(frozen=True)
class PredictionRow:
    """One model's outcome on one episode.

    Attributes:
        title: Names the episode and the model (``episode 3, ours``).
        true: The recorded last frame, shape (M, P, 3), metres, world frame.
        predicted: The model's last frame on the same basis, shape (M, P, 3).
    """

    title: str
    true: np.ndarray
    predicted: np.ndarray


def prediction_panels(rows: list[list[PredictionRow]], path: str | Path):
    """Writes the figure: one line of panels per entry of ``rows`` (an episode), a top and a
    front panel per :class:`PredictionRow` in it; returns the matplotlib ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    columns = 2 * max(len(row) for row in rows)
    figure = Figure(figsize=(PANEL_IN * columns, PANEL_IN * len(rows) + 0.6), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.subplots(len(rows), columns, squeeze=False)
    objects = 0
    for line, row in enumerate(rows):
        for column, prediction in enumerate(row):
            objects = max(objects, len(prediction.predicted))
            for offset, (view, (horizontal, vertical)) in enumerate(VIEWS.items()):
                axes = grid[line][2 * column + offset]
                (h, h_limits), (v, v_limits) = horizontal, vertical
                for points in prediction.true:
                    axes.scatter(
                        points[:, h], points[:, v], s=9, facecolors="none", edgecolors="0.6", linewidths=0.6
                    )
                for index, points in enumerate(prediction.predicted):
                    axes.scatter(points[:, h], points[:, v], s=3, color=COLOURS[index % len(COLOURS)])
                axes.set_xlim(*h_limits)
                axes.set_ylim(*v_limits)
                axes.set_aspect("equal")
                axes.set_title(f"{prediction.title}: {view}", fontsize=8)
                axes.set_xlabel(f"world {AXIS_NAMES[h]} (m)", fontsize=7)
                axes.set_ylabel(f"world {AXIS_NAMES[v]} (m)", fontsize=7)
                axes.tick_params(labelsize=6)
    handles = [
        Line2D([], [], marker="o", linestyle="", markerfacecolor="none", markeredgecolor="0.6", label="true")
    ] + [
        Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            color=COLOURS[index % len(COLOURS)],
            label=f"predicted, object {index}",
        )
        for index in range(objects)
    ]
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=7, frameon=False)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI)  # the format from the extension (png, svg, pdf, ...)
    return figure


def prediction_figure(models: dict, episodes: list[Episode], path: str | Path):
    """Writes a PNG comparing each model's rollout outcome with the truth (one row per
    episode, a top and a front panel per model); returns the matplotlib ``Figure``."""
    rows = [
        [
            PredictionRow(
                title=f"episode {episode.index}, {name}",
                true=episode.object_particles[-1],
                predicted=predicted_basis(model, episode),  # the common basis: 64 points per object
            )
            for name, model in models.items()
        ]
        for episode in episodes
    ]
    return prediction_panels(rows, path)
