"""The cell-file reference in docs/ is the one the schema generates, and it covers every key."""

from pathlib import Path

from executive.config import schema_reference
from executive.config.schema import CellConfig

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "cell-schema.md"


def test_the_committed_reference_is_the_generated_one():
    generated = schema_reference.render()
    committed = COMMITTED.read_text() if COMMITTED.is_file() else ""
    assert committed == generated, (
        "docs/cell-schema.md differs from what executive/config/schema.py generates; "
        f"regenerate it with `{schema_reference.REGENERATE_COMMAND}` and commit the result"
    )


def test_every_model_and_key_of_the_schema_has_its_row():
    text = schema_reference.render()
    json_schema = CellConfig.model_json_schema()
    models = {"CellConfig": json_schema, **json_schema["$defs"]}
    for name, model in models.items():
        section = text.split(f"\n## {name}\n", 1)[1].split("\n## ", 1)[0]
        for key in model["properties"]:
            assert f"\n| `{key}` |" in section, f"{name}.{key} has no row"


def test_a_field_comment_is_found_above_and_beside_the_field():
    source = (
        "class Example:\n"
        '    """Doc."""\n'
        "\n"
        "    # The first line above,\n"
        "    # and the second.\n"
        "    width_m: float = (\n"
        "        0.3  # the trailing part\n"
        "    )\n"
        "\n"
        "    # Separated by a blank line from nothing below.\n"
        "\n"
        "    depth_m: float = 0.1\n"
        "    height_m: float = 0.2  # beside it\n"
    )
    comments = schema_reference.field_comments(source)
    assert comments == {
        ("Example", "width_m"): "The first line above, and the second. the trailing part",
        ("Example", "height_m"): "beside it",
    }


def test_an_inherited_field_takes_its_base_models_comment():
    text = schema_reference.render()
    positive_range = text.split("\n## PositiveRange\n", 1)[1].split("\n## ", 1)[0]
    assert "lower end, in the unit of the key that holds the range" in positive_range


def test_main_writes_the_reference_where_it_is_told(tmp_path):
    out = tmp_path / "reference.md"
    assert schema_reference.main(["--out", str(out)]) == 0
    assert out.read_text() == schema_reference.render()
