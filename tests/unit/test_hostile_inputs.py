"""Hostile input files: refused in one line with exit 2, never run, never hang, no traceback.

A cell file, the checkpoints it names and its demonstration can come from anyone. Each case
runs the ``executive`` command as a user would (a subprocess, with a hang guard where the
input used to hang it) or the loader the command uses, and checks for exactly one
``error:`` line that names the file and the problem.
"""

from __future__ import annotations

import builtins
import pickle
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from executive.config.demonstrations import DEMOS_DIR, DemonstrationError, load_demonstration
from executive.config.loading import ConfigError, load_cell
from tests.cli_helpers import ROOT, run_executive

CELL_DIR = ROOT / "cell_configs"
BASE_TEXT = (CELL_DIR / "shelf_035.yaml").read_text(encoding="utf-8")
DEMO = DEMOS_DIR / "shelf_035_sweep_push_transport.yaml"
HANG_GUARD_S = 60  # each refusal takes about a second; unguarded, the inputs below hang for minutes

# A "billion laughs": 9 anchors, each a list of 9 aliases of the one before (9**9 values).
ALIAS_BOMB = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
    f"{name}: &{name} [{','.join([f'*{previous}'] * 9)}]\n" for previous, name in zip("abcdefgh", "bcdefghi")
)


class _Payload:
    """Unpickling this creates ``marker`` (what a hostile checkpoint's code would do)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (builtins.open, (self.marker, "w"))


def _folder(tmp_path: Path) -> Path:
    """``tmp_path`` laid out like cell_configs/: the catalog and the demos beside the cell files."""
    (tmp_path / "catalog").mkdir(exist_ok=True)
    shutil.copyfile(CELL_DIR / "catalog" / "objects.yaml", tmp_path / "catalog" / "objects.yaml")
    shutil.copytree(DEMOS_DIR, tmp_path / "demos", dirs_exist_ok=True)
    return tmp_path


def _write_cell(tmp_path: Path, text: str, name: str = "cell.yaml") -> Path:
    path = _folder(tmp_path) / name
    path.write_text(text, encoding="utf-8")
    return path


def _cell_with(tmp_path: Path, *, demonstration: Path = DEMO, checkpoints: dict | None = None) -> Path:
    """shelf_035 with its demonstration (and checkpoints) at the given paths."""
    data = yaml.safe_load(BASE_TEXT)
    data["demonstration"] = str(demonstration)
    if checkpoints:
        data["model"]["checkpoints"] = {skill: str(path) for skill, path in checkpoints.items()}
    return _write_cell(tmp_path, yaml.safe_dump(data, sort_keys=False))


def _error_line(result: subprocess.CompletedProcess, *fragments: str) -> str:
    """The one ``error:`` line of a refused command, checked to hold every fragment."""
    assert "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.returncode == 2, (result.returncode, result.stderr[-3000:])
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr[-3000:]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def _cell_problem(path: Path) -> str:
    """The one problem ``load_cell`` gives for ``path``."""
    with pytest.raises(ConfigError) as raised:
        load_cell(path)
    assert len(raised.value.problems) == 1, raised.value.problems
    return raised.value.problems[0]


def _demonstration_problem(path: Path) -> str:
    """The one line ``load_demonstration`` gives for ``path`` (it names the file)."""
    with pytest.raises(DemonstrationError) as raised:
        load_demonstration(path)
    lines = str(raised.value).splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}: "), lines
    return lines[0]


# ---------------------------------------------------------------------------------------
# Checkpoints: loaded as plain data, never unpickled


def test_a_pickle_named_as_a_checkpoint_is_refused_without_running_it(tmp_path):
    import torch

    marker = tmp_path / "marker"
    hostile = tmp_path / "hostile.pt"
    torch.save(_Payload(marker), hostile)
    result = run_executive(
        "run", str(_cell_with(tmp_path, checkpoints={"sweep": hostile})), timeout_s=HANG_GUARD_S
    )
    assert not marker.exists(), "the checkpoint's code ran"
    _error_line(result, "cell.yaml", str(hostile), "refused")


def test_a_bare_pickle_is_refused_by_the_model_loader_without_running_it(tmp_path, recwarn):
    from models.dynamics.training import TrainingError, load_model

    marker = tmp_path / "marker"
    hostile = tmp_path / "hostile.pt"
    hostile.write_bytes(pickle.dumps(_Payload(marker), protocol=4))
    with pytest.raises(TrainingError, match="not a readable checkpoint") as raised:
        load_model(hostile)
    assert not marker.exists(), "the checkpoint's code ran"
    assert str(raised.value).startswith(f"{hostile}: ") and "\n" not in str(raised.value)
    assert not [str(w.message) for w in recwarn if "pickle" in str(w.message)]  # no second stderr line


def test_every_shipped_checkpoint_still_loads():
    from models.dynamics.training import load_model

    paths = sorted((ROOT / "models" / "checkpoints").glob("*.pt"))
    assert len(paths) >= 15
    for path in paths:
        assert sum(weight.numel() for weight in load_model(path, test_error=False).parameters()) > 0, path


# ---------------------------------------------------------------------------------------
# Cell files: aliases, size, depth, merge keys, keys that are not plain values


def test_an_alias_bomb_is_refused_at_once_naming_its_first_alias(tmp_path):
    path = _write_cell(tmp_path, ALIAS_BOMB)
    assert len(ALIAS_BOMB.encode()) < 400
    result = run_executive("validate", str(path), timeout_s=HANG_GUARD_S)
    _error_line(result, str(path), "line 2", "alias *a")


def test_an_alias_in_a_cell_file_is_refused_naming_its_line(tmp_path):
    box = "{size_m: {min: [0.12, 0.03, 0.24], max: [0.20, 0.05, 0.30]}, density_kg_m3: {min: 50, max: 300}}"
    text = BASE_TEXT.replace(
        f"    - random_box: {box}\n" * 3,
        f"    - random_box: &box {box}\n    - random_box: *box\n    - random_box: *box\n",
    )
    assert text != BASE_TEXT
    line = text.splitlines().index("    - random_box: *box") + 1
    result = run_executive("validate", str(_write_cell(tmp_path, text)), timeout_s=HANG_GUARD_S)
    _error_line(result, "cell.yaml", f"line {line}", "alias *box", "not allowed")


def test_a_cell_file_over_1_mib_is_refused(tmp_path):
    path = _write_cell(tmp_path, BASE_TEXT + ("# padding\n" * 120_000))
    result = run_executive("validate", str(path), timeout_s=HANG_GUARD_S)
    _error_line(result, str(path), "too large", "1 MiB")


@pytest.mark.parametrize(
    ("nesting", "line"),
    [
        ("shelf: " + "[" * 500 + "]" * 500 + "\n", 2),
        # The top level is the first mapping, shelf's the second (line 3), ... the 65th on line 66.
        ("shelf:\n" + "".join("  " * i + "  a:\n" for i in range(500)), 66),
    ],
    ids=["lists", "mappings"],
)
def test_nesting_500_deep_is_refused_in_one_line(tmp_path, nesting, line):
    path = _write_cell(tmp_path, "cell_id: deep\n" + nesting)
    result = run_executive("validate", str(path), timeout_s=HANG_GUARD_S)
    _error_line(result, str(path), f"line {line},", "nested more than 64")


def test_nesting_within_the_limit_reaches_the_schema(tmp_path):
    path = _write_cell(tmp_path, "cell_id: deep\nshelf: " + "[" * 60 + "]" * 60 + "\n")
    with pytest.raises(ConfigError) as raised:
        load_cell(path)
    assert not any("nested" in line for line in raised.value.problems)
    assert any(line.startswith("shelf:") for line in raised.value.problems)


def test_a_merge_key_is_refused_as_a_merge_key(tmp_path):
    text = BASE_TEXT.replace("shelf:\n  width_m: 0.35\n", "shelf:\n  <<: {width_m: 0.35}\n")
    assert text != BASE_TEXT
    line = text.splitlines().index("  <<: {width_m: 0.35}") + 1
    result = run_executive("validate", str(_write_cell(tmp_path, text)), timeout_s=HANG_GUARD_S)
    _error_line(result, "cell.yaml", f"line {line}", "merge keys (<<) are not allowed")


@pytest.mark.parametrize(
    ("key", "kind"),
    [
        ("2024-01-01: x\n", "a date"),
        ("? [a, b]\n: x\n", "a list"),
        ("? {a: b}\n: x\n", "a mapping"),
        ("!!binary aGVsbG8=: x\n", "binary data"),
    ],
    ids=["date", "list", "mapping", "binary"],
)
def test_a_key_that_is_not_text_or_a_number_is_refused(tmp_path, key, kind):
    path = _write_cell(tmp_path, BASE_TEXT + key)
    result = run_executive("validate", str(path), timeout_s=HANG_GUARD_S)
    line = len(BASE_TEXT.splitlines()) + 1
    _error_line(result, str(path), f"line {line}", f"a key must be text or a number, not {kind}")


@pytest.mark.parametrize(
    ("old", "new", "problem"),
    [
        ("seed: 0\n", "seed: " + "9" * 5000 + "\n", "cannot read this value"),
        ("description: 0.35 m shelf", "description: 2024-13-45 #", "month must be in 1..12"),
    ],
    ids=["5000-digit-integer", "impossible-date"],
)
def test_a_value_yaml_cannot_convert_is_one_line(tmp_path, old, new, problem):
    text = BASE_TEXT.replace(old, new, 1)
    assert text != BASE_TEXT
    assert problem in _cell_problem(_write_cell(tmp_path, text))


# ---------------------------------------------------------------------------------------
# Demonstration files


def test_an_alias_bomb_as_the_demonstration_is_refused_at_once(tmp_path):
    demonstration = tmp_path / "bomb.yaml"
    demonstration.write_text(ALIAS_BOMB)
    result = run_executive(
        "run", str(_cell_with(tmp_path, demonstration=demonstration)), timeout_s=HANG_GUARD_S
    )
    _error_line(result, "cell.yaml", str(demonstration), "line 2", "alias *a")


def test_a_demonstration_of_random_bytes_is_refused_in_one_line(tmp_path):
    path = tmp_path / "noise.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    assert "not UTF-8 text" in _demonstration_problem(path)


@pytest.mark.parametrize("kind", ["directory", "/dev/null"])
def test_a_demonstration_that_is_not_a_regular_file_says_what_it_is(tmp_path, kind):
    target = tmp_path / "demo.yaml" if kind == "directory" else Path(kind)
    if kind == "directory":
        target.mkdir()
    what = "a directory" if kind == "directory" else "a character device"
    assert f"not a regular file ({what})" in _demonstration_problem(target)
    result = run_executive(
        "validate", str(_cell_with(tmp_path, demonstration=target)), timeout_s=HANG_GUARD_S
    )
    _error_line(result, "cell.yaml", f"demonstration: not a regular file ({what}: {target})")


def test_a_key_given_twice_in_a_demonstration_is_refused(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text(DEMO.read_text() + "seed: 5\n")
    line = len(DEMO.read_text().splitlines()) + 1
    problem = _demonstration_problem(path)
    assert f"line {line}" in problem and "duplicate key 'seed'" in problem


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda text: text.replace("\nseed: 0\n", "\n<<: {seed: 0}\n"), "merge keys (<<) are not allowed"),
        (lambda text: text.replace("\nseed: 0\n", "\nseed: &zero 0\nx: *zero\n"), "alias *zero"),
        (lambda text: text + "# padding\n" * 120_000, "too large"),
        (lambda text: text + "deep: " + "[" * 500 + "]" * 500 + "\n", "nested more than 64"),
    ],
    ids=["merge-key", "alias", "over-1-mib", "500-deep"],
)
def test_a_demonstration_using_what_a_cell_file_may_not_is_refused(tmp_path, edit, problem):
    text = edit(DEMO.read_text())
    assert text != DEMO.read_text()
    path = tmp_path / "demo.yaml"
    path.write_text(text)
    assert problem in _demonstration_problem(path)


# -- the object database: a corrupt one is the user's input, refused before any rendering ---


@pytest.mark.parametrize("verb", ["perceive", "build-db"])
def test_a_database_whose_index_is_not_utf8_is_exit_2_and_left_as_it_was(tmp_path, monkeypatch, capsys, verb):
    from executive import cli
    from perception.object_database import INDEX_FILE

    index = tmp_path / INDEX_FILE
    content = b'{"version": 1, "source": "\xff\xfe", "entries": []}\n'
    index.write_bytes(content)

    def rendered(*args, **kwargs):
        raise AssertionError("references rendered before the database was checked")

    monkeypatch.setattr("executive.cell.open.reference_database", rendered)
    monkeypatch.setattr("executive.perceive.reference_database", rendered)
    cell = str(ROOT / "cell_configs" / "shelf_035.yaml")
    argv = (
        ["perceive", cell, "--db", str(tmp_path)]
        if verb == "perceive"
        else ["perception", "build-db", cell, "--out", str(tmp_path)]
    )
    code = cli.main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert str(index) in lines[0] and "UTF-8" in lines[0]
    assert index.read_bytes() == content  # not written over
