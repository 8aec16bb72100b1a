"""The command's conventions: ``--version``, ``-v`` / ``-q`` through :mod:`logging` on stderr
(results stay on stdout), defaults in ``--help``, one name per output (old names kept as
hidden aliases), ``executive schema``, every behaviour a node of the DOT tree, and the one
line an installation without ``make setup`` gets."""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from executive import cli
from executive.commands import validate

ROOT = Path(__file__).resolve().parents[2]
CELL = str(ROOT / "cell_configs" / "shelf_035.yaml")
CELL_FILES = sorted((ROOT / "cell_configs").glob("*.yaml"))


def _main(capsys, argv: list[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# -- --version ------------------------------------------------------------------------------


def test_version_prints_the_package_version_and_exits_0(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as raised:
        cli.main(["--version"])
    assert raised.value.code == 0
    assert capsys.readouterr().out == f"executive {metadata.version('stowing-executive')}\n"


def test_without_package_metadata_the_version_is_pyprojects(monkeypatch):
    import tomllib
    from importlib import metadata

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert cli.version() == declared


# -- -v / -q --------------------------------------------------------------------------------


@pytest.fixture()
def noisy_validate(monkeypatch):
    """validate's summary also logs one progress note (INFO) and one warning."""
    real = validate.summarise

    def summarise(cell):
        logging.getLogger("executive.commands.validate").info("a progress note")
        logging.getLogger("executive.commands.validate").warning("a warning")
        return real(cell)

    monkeypatch.setattr(validate, "summarise", summarise)


@pytest.mark.parametrize(
    ("argv", "note", "warning"),
    [
        (["validate", CELL], False, True),
        (["-v", "validate", CELL], True, True),
        (["validate", CELL, "-v"], True, True),
        (["-q", "validate", CELL], False, False),
        (["validate", CELL, "--quiet"], False, False),
        (["-v", "validate", CELL, "-q"], False, True),  # one step up, one down
    ],
)
def test_verbosity_chooses_the_diagnostics_on_stderr_and_never_touches_stdout(
    capsys, noisy_validate, argv, note, warning
):
    code, out, err = _main(capsys, argv)
    assert code == 0
    assert out.startswith("shelf_035: valid") and "progress note" not in out and "a warning" not in out
    assert ("validate INFO executive.commands.validate: a progress note" in err) is note, err
    assert ("validate WARNING executive.commands.validate: a warning" in err) is warning, err


def test_main_leaves_the_logging_configuration_as_it_found_it(capsys, noisy_validate):
    root = logging.getLogger()
    before = (list(root.handlers), root.level, logging.getLogger("executive").level)
    _main(capsys, ["-vv", "validate", CELL])
    assert (list(root.handlers), root.level, logging.getLogger("executive").level) == before


@pytest.mark.parametrize(
    ("argv", "level"),
    [
        (["validate", CELL], logging.WARNING),
        (["-v", "validate", CELL], logging.INFO),
        (["-vv", "validate", CELL], logging.DEBUG),
        (["-v", "validate", CELL, "-v"], logging.DEBUG),
        (["-vvvv", "validate", CELL], logging.DEBUG),
        (["-qq", "validate", CELL], logging.ERROR),
        (["bench", "control", CELL, "-v"], logging.INFO),
        (["serve", CELL], logging.INFO),  # a service logs each order by default
        (["serve", CELL, "-q"], logging.WARNING),
        (["robot-server", CELL, "--sim", "--quiet"], logging.WARNING),
    ],
)
def test_the_log_level_of_each_command_line(argv, level):
    assert cli.log_level(cli.build_parser().parse_args(argv)) == level


# -- --help ---------------------------------------------------------------------------------


def test_help_shows_the_defaults_and_hides_the_old_names(capsys):
    with pytest.raises(SystemExit):
        cli.main(["bench", "control", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 20)" in text  # --trials
    assert "--seed SEED the first scene seed (default: 0)" in text
    assert "--report PATH" in text and "--json" not in text
    assert "(default: False)" not in text and "(default: None)" not in text


OUTPUT_ALIASES = [
    (["bench", "control", CELL], "--json", "--report"),
    (["eval-dynamics", "--skill", "push", "--data", "d"], "--json", "--report"),
    (["perceive", CELL], "--json", "--report"),
    (["rl", "eval", "--policy", "p", "--cell", CELL], "--json", "--report"),
]


@pytest.mark.parametrize(("argv", "old", "new"), OUTPUT_ALIASES, ids=[a[0][0] for a in OUTPUT_ALIASES])
def test_an_old_output_flag_still_names_the_same_output(argv, old, new):
    parser = cli.build_parser()
    assert parser.parse_args([*argv, old, "out.json"]).report == Path("out.json")
    assert parser.parse_args([*argv, new, "out.json"]).report == Path("out.json")


def _leaf_parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    verbs = [action for action in parser._actions if isinstance(action, argparse._SubParsersAction)]
    if not verbs:
        return [parser]
    return [leaf for child in verbs[0].choices.values() for leaf in _leaf_parsers(child)]


def test_every_verb_names_its_json_result_report():
    """No verb offers a visible ``--json``: the JSON result file is ``--report`` everywhere."""
    parsers = _leaf_parsers(cli.build_parser())
    assert len(parsers) >= 20  # every verb and sub-verb
    for parser in parsers:
        visible = [action for action in parser._actions if action.help is not argparse.SUPPRESS]
        assert not any("--json" in action.option_strings for action in visible), parser.prog


# -- executive schema -----------------------------------------------------------------------


def test_schema_prints_the_cell_files_json_schema(capsys):
    code, out, err = _main(capsys, ["schema"])
    assert code == 0 and err == ""
    schema = json.loads(out)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["title"] == "executive cell file"
    assert {"shelf", "shelf_objects", "table_item", "cameras", "skills"} <= set(schema["required"])
    assert schema["additionalProperties"] is False  # extra="forbid": a misspelt key is flagged


def test_schema_out_writes_the_same_schema(capsys, tmp_path):
    _, printed, _ = _main(capsys, ["schema"])
    out = tmp_path / "editor" / "cell.schema.json"
    code, stdout, _ = _main(capsys, ["schema", "--out", str(out)])
    assert code == 0 and stdout == f"schema written to {out}\n"
    assert out.read_text() == printed


def test_schema_out_to_a_folder_is_one_error_line(capsys, tmp_path):
    code, _, err = _main(capsys, ["schema", "--out", str(tmp_path)])
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("error: --out: ")


@pytest.mark.parametrize("path", CELL_FILES, ids=[p.name for p in CELL_FILES])
def test_every_shipped_cell_file_satisfies_the_schema(path):
    jsonschema = pytest.importorskip("jsonschema")
    from executive.commands.schema import cell_file_schema

    validator = jsonschema.Draft202012Validator(cell_file_schema())
    assert [error.message for error in validator.iter_errors(yaml.safe_load(path.read_text()))] == []


def test_the_schema_flags_a_misspelt_key():
    jsonschema = pytest.importorskip("jsonschema")
    from executive.commands.schema import cell_file_schema

    data = yaml.safe_load(Path(CELL).read_text())
    data["shelf"]["widht_m"] = 0.3
    messages = [e.message for e in jsonschema.Draft202012Validator(cell_file_schema()).iter_errors(data)]
    assert any("'widht_m' was unexpected" in message for message in messages), messages


# -- executive tree --format dot ------------------------------------------------------------


def _compiled_tree(mode: str = "planned"):
    from executive.config.loading import load_cell
    from executive.tree.compiler import compile_tree

    return compile_tree(load_cell(CELL).config, mode=mode)


def _dot_nodes(text: str) -> dict[str, str]:
    """{node id: label} of a DOT text, parsed by pydot (the defaults statements left out)."""
    import pydot

    (graph,) = pydot.graph_from_dot_data(text)
    return {
        node.get_name(): node.get("label").strip('"').replace('\\"', '"')
        for node in graph.get_nodes()
        if node.get_name() not in ("node", "edge", "graph")
    }


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # pydot's parser on pyparsing 3
@pytest.mark.parametrize("mode", ["planned", "heuristic"])
def test_the_dot_tree_has_a_node_per_behaviour_labelled_with_its_name(capsys, mode):
    root = _compiled_tree(mode)
    names = [behaviour.name for behaviour in root.iterate()]
    assert any(":" in name for name in names)  # the names Graphviz would read as ports
    code, out, _ = _main(
        capsys, ["tree", CELL, "--format", "dot", *(["--heuristic"] if mode == "heuristic" else [])]
    )
    assert code == 0
    nodes = _dot_nodes(out)
    assert len(nodes) == len(names)
    assert sorted(nodes.values()) == sorted(names)


@pytest.mark.skipif(shutil.which("dot") is None, reason="needs Graphviz's dot")
def test_graphviz_draws_every_behaviour(capsys):
    code, out, _ = _main(capsys, ["tree", CELL, "--format", "dot"])
    plain = subprocess.run(["dot", "-Tplain"], input=out, capture_output=True, text=True, check=True).stdout
    drawn = [line for line in plain.splitlines() if line.startswith("node ")]
    assert len(drawn) == len(list(_compiled_tree().iterate()))


def test_tree_out_writes_the_dot_file(capsys, tmp_path):
    _, printed, _ = _main(capsys, ["tree", CELL, "--format", "dot"])
    out = tmp_path / "tree.dot"
    code, stdout, _ = _main(capsys, ["tree", CELL, "--format", "dot", "--out", str(out)])
    assert code == 0 and stdout == f"tree written to {out}\n" and out.read_text() == printed


@pytest.mark.parametrize(
    ("format_", "name", "says"),
    [
        ("ascii", "tree.json", "no JSON form"),
        ("dot", "tree.png", "a .png file holds --format png, not dot"),
        ("ascii", "tree.dot", "a .dot file holds --format dot, not ascii"),
        ("png", "tree.txt", "give a .png path"),
    ],
)
def test_an_out_name_that_contradicts_the_format_is_one_error_line(capsys, tmp_path, format_, name, says):
    out = tmp_path / name
    code, _, err = _main(capsys, ["tree", CELL, "--format", format_, "--out", str(out)])
    assert code == 2 and len(err.splitlines()) == 1 and says in err and not out.exists()


def test_png_without_graphviz_is_one_line_saying_to_install_it(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    out = tmp_path / "tree.png"
    code, _, err = _main(capsys, ["tree", CELL, "--format", "png", "--out", str(out)])
    assert code == 2 and len(err.splitlines()) == 1
    assert "install Graphviz" in err and "make setup" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


# -- an installation without make setup -----------------------------------------------------


@pytest.fixture()
def installed(monkeypatch):
    """Pretend the named distributions are what is installed (name -> version)."""
    from executive import environment_check

    versions: dict[str, str] = {}
    monkeypatch.setattr(environment_check, "_installed", versions.get)
    environment_check.installation_problem.cache_clear()
    yield versions
    environment_check.installation_problem.cache_clear()


def test_without_robosuite_every_verb_says_to_run_make_setup(capsys, installed):
    installed.update({"opencv-python-headless": "4.11.0"})
    code, out, err = _main(capsys, ["validate", CELL])
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "robosuite is not installed" in err and "make setup" in err and "--no-deps" in err


def test_a_second_opencv_is_named(capsys, installed):
    installed.update({"robosuite": "1.5.2", "opencv-python-headless": "4.11.0", "opencv-python": "4.11.0"})
    code, _, err = _main(capsys, ["validate", CELL])
    assert code == 2 and len(err.splitlines()) == 1 and "opencv-python installed beside" in err


def test_packages_installed_without_the_checkouts_checkpoints_are_named(
    capsys, installed, monkeypatch, tmp_path
):
    from executive import environment_check

    installed.update({"robosuite": "1.5.2", "opencv-python-headless": "4.11.0"})
    monkeypatch.setattr(environment_check, "CHECKPOINT_DIR", tmp_path / "models" / "checkpoints")
    code, _, err = _main(capsys, ["validate", CELL])
    assert code == 2 and len(err.splitlines()) == 1
    assert "no shipped checkpoints" in err and "make setup" in err and "pip install -e" in err


def test_the_checkpoint_folder_is_the_one_cells_read():
    from executive.config.loading import CHECKPOINT_DIR
    from executive.environment_check import CHECKPOINT_DIR as CHECKED

    assert CHECKED == CHECKPOINT_DIR


def test_the_installation_make_setup_makes_passes(installed):
    from executive.environment_check import installation_problem

    installed.update({"robosuite": "1.5.2", "opencv-python-headless": "4.11.0"})
    assert installation_problem() is None
