"""Learning curves of a training run: return and final-state error against environment steps.

:func:`read_curve` joins a run's episode logs (``OUT/logs/from_step_N.monitor.csv``, one per
run segment, in step order) into one :class:`LearningCurve`; :func:`plot_curves` draws one
or more runs on a figure (matplotlib, Agg backend) and writes it.

An episode's environment step is ``N`` (its segment's first step) plus the lengths of the
segment's finished episodes up to and including it. With several environment processes the
episodes still running elsewhere are not counted yet, so the step is low by at most one
episode per other process (940 control steps, or 3 primitives, on shelf_035).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_SEGMENT = re.compile(r"from_step_(\d+)\.monitor\.csv$")
ROLLING_EPISODES = 10  # the curves' running mean, in episodes


@dataclass(frozen=True)
class LearningCurve:
    """One run's finished training episodes, in step order.

    Attributes:
        label: The run's name on a figure.
        env_steps: (E,) environment steps at each episode's end.
        episode_return: (E,) the sum of the environment's (un-normalised) rewards.
        final_mse_mm2: (E,) the final-state MSE against the goal, mm^2.
        success: (E,) the cell's success check.
    """

    label: str
    env_steps: np.ndarray
    episode_return: np.ndarray
    final_mse_mm2: np.ndarray
    success: np.ndarray

    def __len__(self) -> int:
        return len(self.env_steps)


def read_curve(folder: Path, label: str | None = None) -> LearningCurve:
    """The learning curve of the run in ``folder`` (an ``executive rl train`` output folder).

    Raises:
        FileNotFoundError: ``folder/logs`` holds no episode log.
    """
    logs = sorted(
        (
            (int(m.group(1)), path)
            for path in (folder / "logs").glob("*.monitor.csv")
            if (m := _SEGMENT.search(path.name))
        ),
    )
    if not logs:
        raise FileNotFoundError(f"{folder / 'logs'}: no *.monitor.csv episode log")
    steps, returns, errors, successes = [], [], [], []
    for first_step, path in logs:
        with path.open(newline="") as file:
            next(file)  # the monitor's JSON header line
            done = first_step
            for row in csv.DictReader(file):
                done += int(row["l"])
                steps.append(done)
                returns.append(float(row["r"]))
                errors.append(float(row["final_mse_mm2"]))
                successes.append(row["success"] == "True")
    return LearningCurve(
        label=label or folder.name,
        env_steps=np.asarray(steps, dtype=np.int64),
        episode_return=np.asarray(returns),
        final_mse_mm2=np.asarray(errors),
        success=np.asarray(successes, dtype=bool),
    )


def rolling_mean(values: np.ndarray, window: int = ROLLING_EPISODES) -> np.ndarray:
    """(E,) the mean of each value and the up to ``window - 1`` before it."""
    cumulative = np.cumsum(np.insert(np.asarray(values, dtype=float), 0, 0.0))
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(0, ends - window)
    return (cumulative[ends] - cumulative[starts]) / (ends - starts)


def _thousands(steps: float, _position: int) -> str:
    """An axis tick: 50k rather than 50000, so that six ticks fit under a panel."""
    return f"{steps / 1000:g}k" if abs(steps) >= 1000 else f"{steps:g}"


def plot_curves(curves: list[LearningCurve], path: Path, title: str, unit: str = "control steps") -> None:
    """Writes a two-panel figure to ``path``: return and final-state MSE (10^3 mm^2, log
    scale) against environment steps; each episode a faint dot, the running mean of
    :data:`ROLLING_EPISODES` episodes a line, one colour per curve."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.8), layout="constrained")
    FigureCanvasAgg(figure)
    axes_return, axes_error = figure.subplots(1, 2)
    for index, curve in enumerate(curves):
        colour = f"C{index}"
        axes_return.plot(curve.env_steps, curve.episode_return, ".", color=colour, alpha=0.2, markersize=3)
        axes_return.plot(curve.env_steps, rolling_mean(curve.episode_return), color=colour, label=curve.label)
        error_1000 = curve.final_mse_mm2 / 1000.0
        axes_error.plot(curve.env_steps, error_1000, ".", color=colour, alpha=0.2, markersize=3)
        axes_error.plot(curve.env_steps, rolling_mean(error_1000), color=colour, label=curve.label)
    axes_return.set(xlabel=f"environment steps ({unit})", ylabel="episode return", title="return")
    axes_error.set(
        xlabel=f"environment steps ({unit})",
        ylabel="final-state MSE (10^3 mm^2)",
        yscale="log",
        title="final-state error against the goal",
    )
    for axes in (axes_return, axes_error):
        axes.xaxis.set_major_formatter(_thousands)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8)
    figure.suptitle(f"{title} (dots: episodes; lines: mean of {ROLLING_EPISODES})")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
