"""Verbs that need the simulator's physics refuse a zenoh cell at once, in one line."""

import shutil

import yaml

from tests.cli_helpers import run_executive

ZENOH = {"kind": "zenoh", "endpoints": ["tcp/127.0.0.1:7447"], "key_prefix": "stow/test"}


def _zenoh_copy(tmp_path, source):
    data = yaml.safe_load(open(source))
    data["backend"] = dict(ZENOH)
    data.pop("demonstration", None)  # its relative path does not resolve from tmp_path
    (tmp_path / "catalog").mkdir()
    shutil.copy("cell_configs/catalog/objects.yaml", tmp_path / "catalog" / "objects.yaml")
    path = tmp_path / "zenoh.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_bench_control_refuses_a_zenoh_cell_before_any_work(tmp_path):
    result = run_executive("bench", "control", str(_zenoh_copy(tmp_path, "cell_configs/shelf_035.yaml")))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'zenoh.yaml'}: backend.kind: bench control runs on the simulator; "
        "it needs 'sim' (got 'zenoh')"
    ]


def test_collect_refuses_a_zenoh_collection_cell_before_any_work(tmp_path):
    cell = _zenoh_copy(tmp_path, "cell_configs/collection.yaml")
    result = run_executive(
        "collect", "--cell", str(cell), "--skill", "push", "--episodes", "1", "--out", str(tmp_path / "data")
    )
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert (
        "backend.kind: collection records the simulator's physics; it needs 'sim' (got 'zenoh')"
        in result.stderr
    )
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").iterdir())


def test_bench_control_refuses_an_ensemble_that_names_no_checkpoint_kinds_in_one_line():
    result = run_executive("bench", "control", "cell_configs/shelf_035.yaml", "--ensemble", "ours_e1,../x")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == ["error: --ensemble: not checkpoint kinds: ['../x']"]
