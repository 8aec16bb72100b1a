"""The generalisation suite's pure parts (``benchmarks/bench_generalize.py``): the draws, the
failure causes, item stowed, the override test and the paired bootstrap."""

from __future__ import annotations

import pytest
import yaml

from benchmarks import bench_generalize as suite
from executive.cell.report import not_run_step
from executive.config.loading import load_cell

SEEDS = [*suite.SPLITS["test"][:4], *suite.SPLITS["tuning"][:4]]


@pytest.fixture(scope="module")
def template():
    return suite.load_template()


@pytest.fixture(scope="module")
def catalog():
    return suite.load_catalog()


def test_the_splits_are_the_fixed_seed_ranges():
    assert suite.SPLITS["tuning"] == tuple(range(200)) and suite.SPLITS["test"] == tuple(range(1000, 1060))
    assert not set(suite.SPLITS["tuning"]) & set(suite.SPLITS["test"])


def test_the_distribution_is_the_collection_cells_ranges():
    collection = yaml.safe_load(open(suite.ROOT / "cell_configs" / "collection.yaml"))
    width, count = collection["collection"]["shelf_width_m"], collection["collection"]["shelf_object_count"]
    assert suite.SHELF_WIDTH_M == (width["min"], width["max"])
    assert suite.SHELF_OBJECT_COUNT == (count["min"], count["max"])
    tilt = collection["shelf_objects"]["tilt_deg"]
    assert suite.TILT_DEG == (tilt["min"], tilt["max"])
    box = collection["shelf_objects"]["objects"][0]["random_box"]
    assert suite.SHELF_BOX_SIZE_M == (tuple(box["size_m"]["min"]), tuple(box["size_m"]["max"]))
    assert suite.SHELF_BOX_DENSITY_KG_M3 == (box["density_kg_m3"]["min"], box["density_kg_m3"]["max"])
    item = collection["table_item"]["object"]["random_box"]
    assert suite.ITEM_BOX_SIZE_M == (tuple(item["size_m"]["min"]), tuple(item["size_m"]["max"]))
    assert suite.ITEM_BOX_DENSITY_KG_M3 == (item["density_kg_m3"]["min"], item["density_kg_m3"]["max"])


def test_a_draw_is_the_same_for_the_same_seed_and_differs_between_seeds(template, catalog):
    first = suite.draw_cell(1000, template, catalog)
    assert first == suite.draw_cell(1000, template, catalog)
    assert first.data != suite.draw_cell(1001, template, catalog).data
    assert suite.draw_scene(1000, 0, catalog) != suite.draw_scene(1000, 1, catalog)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_drawn_cell_is_inside_the_distribution_on_the_template(seed, template, catalog):
    cell = suite.draw_cell(seed, template, catalog)
    data = cell.data
    assert data["cell_id"] == f"gen_{seed}" and data["seed"] == seed
    # Only the scene parts and the masses' record error differ from shelf_035.yaml.
    for section in ("skills", "planner", "success", "demonstration", "cameras", "table", "backend"):
        assert data[section] == template[section], section
    assert data["model"] == {**template["model"], "mass_error_fraction": 0.2}
    assert {k: v for k, v in data["shelf"].items() if k != "width_m"} == {
        k: v for k, v in template["shelf"].items() if k != "width_m"
    }
    assert suite.SHELF_WIDTH_M[0] <= data["shelf"]["width_m"] <= suite.SHELF_WIDTH_M[1]
    section = data["shelf_objects"]
    assert 2 <= len(section["objects"]) <= 4
    assert section["tilt_deg"] == {"min": 5.0, "max": 30.0}
    assert section["lean_towards"] in ("negative_y", "positive_y")
    factor = suite.draw_scene(seed, cell.draws - 1, catalog)["density_factor"]
    assert suite.DENSITY_FACTOR[0] <= factor <= suite.DENSITY_FACTOR[1]
    placed = [
        (choice, "shelf", suite.SHELF_BOX_SIZE_M, suite.SHELF_BOX_DENSITY_KG_M3)
        for choice in section["objects"]
    ]
    placed.append(
        (data["table_item"]["object"], "table", suite.ITEM_BOX_SIZE_M, suite.ITEM_BOX_DENSITY_KG_M3)
    )
    for choice, role, size_m, density in placed:
        if "catalog" in choice:
            entry = catalog[choice["catalog"]]
            assert entry.role == role and not entry.deformable
        else:
            box = choice["random_box"]
            assert box["size_m"] == {"min": list(size_m[0]), "max": list(size_m[1])}
            # One density factor per cell, on every random box's range.
            assert box["density_kg_m3"] == {
                "min": round(density[0] * factor, 1),
                "max": round(density[1] * factor, 1),
            }
    assert not suite.schema_problems(data, catalog)


def test_prior_none_changes_only_the_planner_prior_and_the_id(template, catalog):
    cell = suite.draw_cell(1002, template, catalog)
    variant = cell.method_data("prior_none")
    assert variant["planner"] == {**cell.data["planner"], "prior": "none"}
    assert variant["cell_id"] == "gen_1002_prior_none"
    assert {k: v for k, v in variant.items() if k not in ("planner", "cell_id", "description")} == {
        k: v for k, v in cell.data.items() if k not in ("planner", "cell_id", "description")
    }
    assert cell.method_data("planned") is cell.data and cell.data["planner"]["prior"] == "heuristic"


def test_a_written_cell_loads_with_the_projects_loader_and_reruns_its_seed(tmp_path, template, catalog):
    cell = suite.draw_cell(1003, template, catalog)
    path = suite.write_cell(tmp_path / "cells", cell.name, cell.data, "# header")
    loaded = load_cell(path)
    assert loaded.config.cell_id == "gen_1003" and loaded.config.seed == 1003
    assert loaded.resolve(loaded.config.demonstration).samefile(
        suite.ROOT / "cell_configs" / "demos" / "shelf_035_sweep_push_transport.yaml"
    )
    assert path.read_text().startswith("# header\n")


def test_a_draw_the_schema_refuses_is_drawn_again_and_counted(template, catalog, monkeypatch):
    real = suite.draw_scene

    def too_narrow_first(seed, draw, catalog):
        scene = real(seed, draw, catalog)
        if draw == 0:  # four thick boxes in the narrowest shelf: the free-slot rule refuses it
            box = suite._random_box(suite.SHELF_BOX_SIZE_M, suite.SHELF_BOX_DENSITY_KG_M3, 1.0)
            scene = {
                **scene,
                "width_m": 0.18,
                "shelf_objects": {**scene["shelf_objects"], "objects": [box] * 4},
            }
        return scene

    monkeypatch.setattr(suite, "draw_scene", too_narrow_first)
    cell = suite.draw_cell(5, template, catalog)
    assert cell.draws == 2 and cell.invalid_reasons[0].startswith("shelf.width_m")
    stats = suite.draw_statistics([cell, suite.DrawnCell(seed=6, data={}, draws=1)])
    assert stats["draws"] == 3 and stats["invalid"] == 1 and stats["invalid_rate"] == pytest.approx(1 / 3)
    assert stats["within_bar"] is False and stats["invalid_by_field"] == {"shelf.width_m": 1}


# -- reports ---------------------------------------------------------------------------------


def _step(skill, status="succeeded", reason=None, params=None, source=None, checks=None):
    return {
        **not_run_step(skill),
        "status": status,
        "attempts": 0 if status == "not_run" else 1,
        "params": params,
        "parameter_source": source,
        "reason": reason,
        "checks": checks or {},
    }


def _report(steps, *, success=False, error=None, interrupted=None, item_in_shelf=False):
    return {
        "success": success,
        "error": error,
        "interrupted": interrupted,
        "steps": steps,
        "objects": [{"name": "item", "role": "item", "in_shelf": item_in_shelf}],
    }


def test_the_failure_cause_comes_from_the_report():
    done = [_step("sweep"), _step("push"), _step("transport", checks={"stowed": True})]
    assert suite.failure_cause(_report(done, success=True)) is None
    scene = _report(
        [_step(s, "not_run") for s in ("sweep", "push", "transport")], error="scene: seed 3: no fit"
    )
    assert suite.failure_cause(scene) == "scene"
    where = {"node": "push: execute push", "step": "push", "tick": 9}
    assert suite.failure_cause(_report(done, interrupted=where)) == "interrupted"
    verification = "sweep verification failed: shelf_0 tilt 14.2 deg (max 10)"
    sweep_failed = [
        _step("sweep", "failed", verification),
        _step("push", "not_run"),
        _step("transport", "not_run"),
    ]
    assert suite.failure_cause(_report(sweep_failed)) == "sweep: failed (verification)"
    hit = "transport: key poses: arm link robot0_link5 hit shelf_wall_left"
    transport_failed = [_step("sweep"), _step("push"), _step("transport", "failed", hit)]
    assert suite.failure_cause(_report(transport_failed)) == "transport: failed (robot fault)"
    posture = "push: posture: posture not reached within 4 s (12.0 deg off)"
    assert suite.failure_cause(_report([_step("sweep"), _step("push", "failed", posture)])) == (
        "push: failed (unreachable)"
    )
    assert suite.failure_cause(_report(done)) == "cell check"  # every step passed, the check did not


@pytest.mark.parametrize(
    ("reason", "kind"),
    [
        (None, None),
        ("sweep: timed out: 12.3 s robot time > max_duration_s 12 s", "timeout"),
        ("transport: the item slipped out of the grasp at key pose 'lift'", "robot fault"),
        ("transport: grasp missed: the fingers closed to 10 mm on a 40 mm item", "robot fault"),
        ("planning failed: RuntimeError: no model", "planning"),
        ("could not start: sweep: y_m=0.3 outside the cell's bounds", "could not start"),
        ("interrupted during push: execute push", "interrupted"),
        ("something new", "other"),
    ],
)
def test_a_reason_gets_a_short_class(reason, kind):
    assert suite.reason_class(reason) == kind


def test_item_stowed_is_the_transport_check_or_the_item_in_the_shelf():
    stowed = _report([_step("sweep"), _step("transport", "failed", checks={"stowed": True})])
    assert suite.item_stowed(stowed) is True
    assert suite.item_stowed(_report([_step("transport", "not_run")], item_in_shelf=True)) is True
    assert suite.item_stowed(_report([_step("transport", "not_run")])) is False


def test_the_trial_report_is_read_from_a_trials_wrapper_or_a_bare_report():
    bare = _report([_step("sweep")])
    assert suite.trial_report(bare) is bare
    assert (
        suite.trial_report({"interrupted": None, "trials": [bare], "success_rate": 0.0, "finished": 1})
        is bare
    )


BOUNDS = {"y_m": (-0.17, 0.17), "h_m": (0.03, 0.10), "d_m": (0.0, 0.25), "theta_deg": (-30.0, 30.0)}
HEURISTIC = {"y_m": 0.0, "h_m": 0.05, "d_m": 0.10, "theta_deg": 0.0}


def test_an_override_is_a_planner_plan_at_least_a_tenth_of_the_scale_from_the_heuristic():
    heuristic = _step("sweep", params=HEURISTIC, source="heuristic")
    # theta 3.0 deg on [-30, 30] is 0.1 of the [-1, 1] scale; 2.9 deg is less.
    moved = _step("sweep", params={**HEURISTIC, "theta_deg": 3.0}, source="planner")
    assert suite.is_override(moved, heuristic, BOUNDS) is True
    nudged = _step("sweep", params={**HEURISTIC, "theta_deg": 2.9, "y_m": 0.001}, source="planner")
    assert suite.is_override(nudged, heuristic, BOUNDS) is False
    assert suite.normalised_change("sweep", moved["params"], HEURISTIC, BOUNDS) == pytest.approx(0.1)
    kept = _step("sweep", params={**HEURISTIC, "y_m": 0.1}, source="planner (kept the heuristic prior)")
    assert suite.is_override(kept, heuristic, BOUNDS) is False
    assert suite.is_override(moved, None, BOUNDS) is None
    assert suite.is_override(moved, _step("sweep", "not_run"), BOUNDS) is None


def test_executed_plans_are_the_planned_steps_that_ran():
    steps = [
        _step("sweep", params=HEURISTIC, source="planner"),
        _step("push", "failed", params={"x_m": 0.0}, source="planner (kept the heuristic prior)"),
        _step("transport", params={"y_m": 0.0}, source="heuristic"),
    ]
    assert [s["skill"] for s in suite.executed_plans(_report(steps + [_step("sweep", "not_run")]))] == [
        "sweep",
        "push",
    ]


def test_the_paired_bootstrap_on_toy_samples():
    every = suite.paired_bootstrap([1, 1, 1, 1], [0, 0, 0, 0])
    assert every == {"pairs": 4, "difference": 1.0, "low": 1.0, "high": 1.0, "excludes_zero": True}
    same = suite.paired_bootstrap([1, 0, 1, 0], [1, 0, 1, 0])
    assert same["difference"] == 0.0 and same["low"] == same["high"] == 0.0 and not same["excludes_zero"]
    # 6 of 10 pairs gain one success, none loses: +0.6, an interval above zero; reproducible.
    mixed = suite.paired_bootstrap([1] * 6 + [0] * 4, [0] * 6 + [0] * 4)
    assert mixed["difference"] == pytest.approx(0.6)
    assert 0.2 <= mixed["low"] < 0.6 < mixed["high"] <= 0.9 and mixed["excludes_zero"]
    assert mixed == suite.paired_bootstrap([1] * 6 + [0] * 4, [0] * 10)
    balanced = suite.paired_bootstrap([1, 0] * 5, [0, 1] * 5)
    assert balanced["low"] < 0 < balanced["high"] and not balanced["excludes_zero"]
    assert suite.paired_bootstrap([], [])["difference"] is None
    with pytest.raises(ValueError, match="differ in length"):
        suite.paired_bootstrap([1], [1, 0])


def test_the_summary_pairs_methods_on_the_same_cells_and_counts_overrides(tmp_path, template, catalog):
    cells = {seed: suite.draw_cell(seed, template, catalog) for seed in (1000, 1001)}
    plan = {**HEURISTIC, "theta_deg": 12.0}

    def trial(seed, method, report):
        return suite.Trial(seed, method, tmp_path / "c.yaml", tmp_path / f"{seed}{method}.json", 0, report)

    done = [_step("push"), _step("transport", checks={"stowed": True})]
    trials = {
        (1000, "planned"): trial(
            1000, "planned", _report([_step("sweep", params=plan, source="planner"), *done], success=True)
        ),
        (1000, "heuristic"): trial(
            1000,
            "heuristic",
            _report([_step("sweep", "failed", "sweep verification failed: x", HEURISTIC, "heuristic")]),
        ),
        (1001, "planned"): trial(
            1001,
            "planned",
            _report(
                [_step("sweep", params=HEURISTIC, source="planner (kept the heuristic prior)"), *done],
                success=True,
            ),
        ),
        (1001, "heuristic"): trial(
            1001,
            "heuristic",
            _report([_step("sweep", params=HEURISTIC, source="heuristic"), *done], success=True),
        ),
    }
    draws = suite.draw_statistics(list(cells.values()))
    summary = suite.summarise("test", [1000, 1001], ["planned", "heuristic"], trials, cells, draws)
    assert summary["methods"]["heuristic"]["causes"] == {"sweep: failed (verification)": 1}
    assert summary["methods"]["planned"]["successes"] == 2
    [paired] = summary["paired"]
    assert paired["pairs"] == 2 and paired["difference"] == pytest.approx(0.5)
    [overrides] = summary["overrides"]
    assert overrides["executed_plans"] == 2 and overrides["overrides"] == 1
    assert overrides["override_rate"] == pytest.approx(0.5) and overrides["trials_with_override"] == [1000]
    assert (
        overrides["success_rate_with_override"] == 1.0
        and overrides["baseline_success_rate_with_override"] == 0.0
    )
    text = suite.markdown(summary)
    assert "| failed: sweep: failed (verification) | 1 | 50.0 % |" in text
    assert "| planned - heuristic | 2 |" in text
