"""The figures are matplotlib plots with labelled axes and legends, written as readable PNGs:
each figure function drawn on small synthetic data (the benchmarks that feed them take hours)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def benchmark_scripts(monkeypatch):
    """The benchmark scripts import each other by name, as when run from benchmarks/."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))


def _assert_png(path: Path, min_width_px: int = 300) -> None:
    from matplotlib.image import imread

    image = imread(path)
    assert image.ndim == 3 and image.shape[1] >= min_width_px and image.shape[0] >= 200, image.shape
    assert image[..., :3].std() > 0.01  # something was drawn on the white


def _assert_labelled(axes, *, legend: bool = True) -> None:
    assert axes.get_xlabel(), "no x label"
    if legend:
        assert axes.get_legend() is not None or axes.figure.legends, "no legend"


def test_prediction_figure_has_a_top_and_a_front_panel_per_model_with_metre_axes(tmp_path):
    from models.dynamics.figures import PredictionRow, prediction_panels

    rng = np.random.default_rng(0)
    true = rng.uniform([-0.2, -0.2, 0.8], [0.2, 0.2, 1.1], size=(3, 64, 3))
    rows = [
        [
            PredictionRow(f"episode {e}, {name}", true, true + rng.normal(0, 0.01, true.shape))
            for name in ("a", "b")
        ]
        for e in range(2)
    ]
    path = tmp_path / "prediction.png"
    figure = prediction_panels(rows, path)
    _assert_png(path)
    assert len(figure.axes) == 2 * 2 * 2  # episodes x models x (top, front)
    top, front = figure.axes[0], figure.axes[1]
    assert top.get_xlabel() == "world y (m)" and top.get_ylabel() == "world x (m)"
    assert front.get_ylabel() == "world z (m)"
    assert top.get_xlim()[0] > top.get_xlim()[1]  # world +y to the left, as seen from the robot
    labels = [text.get_text() for text in figure.legends[0].get_texts()]
    assert labels == ["true", "predicted, object 0", "predicted, object 1", "predicted, object 2"]


def test_the_eval_dynamics_figure_accepts_what_matplotlib_writes():
    from executive.commands.eval_dynamics import _writable_image

    assert (
        _writable_image(Path("f.png")) and _writable_image(Path("f.SVG")) and _writable_image(Path("f.pdf"))
    )
    assert not _writable_image(Path("f.txt")) and not _writable_image(Path("figure"))


def test_code_ab_ratio_figure(tmp_path, benchmark_scripts):
    from bench_code_ab import ratio_figure

    path = tmp_path / "ratios.png"
    figure = ratio_figure([("push nograd", 0.9, 0.85, 0.97), ("push grad", 1.05, 0.99, 1.12)], path, "B vs A")
    _assert_png(path)
    (axes,) = figure.axes
    _assert_labelled(axes)
    by_height = sorted(zip(axes.get_yticks(), (label.get_text() for label in axes.get_yticklabels())))
    assert [label for _, label in by_height] == ["push grad", "push nograd"]  # the first row on top


def test_plan_time_figure_has_a_bar_per_path_and_optimiser(tmp_path):
    from benchmarks.bench_planning import plan_time_figure

    paths = ["reference", "eager", "pool"]
    rows = [
        {
            "kind": "ours",
            "skill": skill,
            **{
                f"{p}_{o}_s_per_plan_median": 0.5 + i
                for i, p in enumerate(paths)
                for o in ("random_shooting", "cem", "gradient_descent")
            },
        }
        for skill in ("push", "transport")
    ]
    path = tmp_path / "plans.png"
    figure = plan_time_figure(rows, paths, path)
    _assert_png(path)
    (axes,) = figure.axes
    _assert_labelled(axes)
    assert len(axes.patches) == 2 * 3 * len(paths)  # (skill, optimiser) groups x paths
    assert "ours push, RS" in [label.get_text() for label in axes.get_yticklabels()]


def test_noise_floor_figure_is_on_a_log_scale_with_every_model(tmp_path, benchmark_scripts):
    from dynamics_noise_floor import floor_figure

    rows = [{"index": index, "floor_mm2": 10.0 * (index + 1)} for index in range(6)]
    errors = {
        "ours": {index: 30.0 + index for index in range(6)},
        "object": {index: 80.0 for index in range(4)},
    }
    path = tmp_path / "floor.png"
    figure = floor_figure(rows, errors, path)
    _assert_png(path)
    (axes,) = figure.axes
    _assert_labelled(axes)
    assert axes.get_yscale() == "log" and "mm" in axes.get_ylabel()
    assert sorted(t.get_text() for t in axes.get_legend().get_texts()) == [
        "floor (mass variance)",
        "object MSE",
        "ours MSE",
    ]


def test_training_set_size_figure(tmp_path, benchmark_scripts):
    from training_set_size import size_figure

    results = {"ours": {30: 40.0, 60: 25.0, 120: 18.0}, "object": {30: 60.0, 60: 50.0, 120: 45.0}}
    path = tmp_path / "size.png"
    figure = size_figure(results, 12.0, path)
    _assert_png(path)
    (axes,) = figure.axes
    _assert_labelled(axes)
    assert axes.get_xscale() == axes.get_yscale() == "log"
    assert sorted(t.get_text() for t in axes.get_legend().get_texts()) == ["mass floor", "object", "ours"]


def test_sweep_ranking_tilt_figure_has_one_panel_per_checkpoint_set(tmp_path):
    from benchmarks.sweep_model_ranking import tilt_figure

    candidates = {
        "0": {
            "real_worst_shelf_tilt_deg": [5.0, 30.0, None, 12.0],
            "predicted_worst_shelf_tilt_deg": [7.0, 35.0, 3.0, float("nan")],
            "success": [True, False, False, True],
        }
    }
    results = [
        {"checkpoints": [f"models/checkpoints/sweep_{k}.pt"], "candidates": candidates} for k in ("a", "b")
    ]
    path = tmp_path / "tilt.png"
    figure = tilt_figure(results, 10.0, str(path))
    _assert_png(path)
    assert len(figure.axes) == 2
    assert figure.axes[0].get_title() == "sweep_a" and figure.axes[0].get_ylabel()
    _assert_labelled(figure.axes[0])
    offsets = [collection.get_offsets() for collection in figure.axes[0].collections]
    assert sorted(len(points) for points in offsets) == [1, 1]  # one success, one failure drawn
