"""Every shell command of the README runs and exits 0, so the guide never shows a broken command.

Each ```bash, ```sh, ```shell or ```console block of README.md is split into command lines
(``$ `` prompts in console blocks; ``\\`` continuations joined), and each line runs with
``bash -c`` in the repository root, in README order (later commands read what earlier ones
wrote), with the project's ``.venv/bin`` first on PATH and ``MUJOCO_GL=egl``. A command that
takes long, or writes into the committed tree, runs in the cheap form that ``CHEAP_FORMS``
gives it; one without an entry runs as written and fails if it takes over
``DEFAULT_TIMEOUT_S``, saying to add an entry. The cell-file example of "Writing a cell
file" must validate too.

Excluded from the default suite (marker ``readme``); ``.ci/run`` runs it after ``make test``:
``.venv/bin/python -m pytest -q -m readme tests/docs``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

pytestmark = pytest.mark.readme

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SCRATCH = "out/readme-test"  # cheap forms write here; removed before the commands run
DEFAULT_TIMEOUT_S = 180
SHELL_LANGUAGES = {"bash", "sh", "shell", "console"}


@dataclass(frozen=True)
class Cheap:
    """How the test runs one README command instead of as written.

    Attributes:
        command: The command to run, or None to skip it.
        reason: Why it does not run as written.
        timeout_s: Its time limit.
    """

    command: str | None
    reason: str
    timeout_s: int = DEFAULT_TIMEOUT_S


# The README's command (whitespace collapsed) -> how the test runs it.
CHEAP_FORMS: dict[str, Cheap] = {
    "make run": Cheap(
        "make -n run",
        "sets up .venv/ and plans a whole run: a dry run checks the target; the tour's "
        "`executive run` lines run the same job",
    ),
    "make test": Cheap(None, "the default test suite itself, which .ci/run runs before this file"),
    ".venv/bin/executive run cell_configs/shelf_035.yaml --seed 0 --log out/tour/run.jsonl "
    "--video out/tour/run.mp4 --report out/tour/run.json": Cheap(
        ".venv/bin/executive run cell_configs/shelf_035.yaml --seed 0 --log out/tour/run.jsonl "
        "--video out/tour/run.mp4 --report out/tour/run.json",
        "as written: a planned run with its video, minutes on two loaded cores",
        timeout_s=480,
    ),
    ".venv/bin/executive schema --out cell.schema.json": Cheap(
        f".venv/bin/executive schema --out {SCRATCH}/cell.schema.json",
        "writes into the repository root, which is committed",
    ),
    '.venv/bin/executive demo record cell_configs/shelf_035.yaml --seed 0 --sweep "y_m=0.1357,h_m=0.05,d_m=0.16,'
    'theta_deg=10" --push "x_m=0,y_m=-0.141,d_m=0.0908" --transport "y_m=0.074,h_m=0.015,d_m=0,theta_deg=0" '
    "--out cell_configs/demos/my_demo.yaml": Cheap(
        '.venv/bin/executive demo record cell_configs/shelf_035.yaml --seed 0 --sweep "y_m=0.1357,h_m=0.05,'
        'd_m=0.16,theta_deg=10" --push "x_m=0,y_m=-0.141,d_m=0.0908" --transport "y_m=0.074,h_m=0.015,d_m=0,'
        f'theta_deg=0" --out {SCRATCH}/my_demo.yaml',
        "writes into cell_configs/demos/, which is committed",
    ),
    ".venv/bin/executive collect --skill push --episodes 300 --workers 2 --seed 0 --out data/push/train": Cheap(
        f".venv/bin/executive collect --skill push --episodes 10 --workers 1 --seed 0 --out {SCRATCH}/push/train",
        "300 episodes take many minutes; 10 give a training and a validation episode",
    ),
    ".venv/bin/executive collect --skill push --episodes 60 --workers 2 --seed 1 --out data/push/test": Cheap(
        f".venv/bin/executive collect --skill push --episodes 3 --workers 1 --seed 1 --out {SCRATCH}/push/test",
        "60 episodes take minutes",
    ),
    ".venv/bin/executive train --skill push --model ours --data data/push/train --out out/push_ours.pt "
    "--hidden 64 --max-neighbours 6": Cheap(
        f".venv/bin/executive train --skill push --model ours --data {SCRATCH}/push/train "
        f"--out {SCRATCH}/push_ours.pt --hidden 64 --max-neighbours 6 --steps 3",
        "3,000 steps take minutes; 3 steps on the small set above",
    ),
    ".venv/bin/executive eval-dynamics --skill push --data data/push/test --split all out/push_ours.pt "
    "models/checkpoints/push_object.pt --report out/push_eval.json": Cheap(
        f".venv/bin/executive eval-dynamics --skill push --data {SCRATCH}/push/test --split all "
        f"{SCRATCH}/push_ours.pt models/checkpoints/push_object.pt --report {SCRATCH}/push_eval.json",
        "on the small sets above",
    ),
    ".venv/bin/executive bench control cell_configs/shelf_035.yaml --trials 5 --methods ours,heuristic "
    "--report out/control.json": Cheap(
        ".venv/bin/executive bench control cell_configs/shelf_035.yaml --trials 1 --methods heuristic "
        f"--report {SCRATCH}/control.json",
        "10 planned and heuristic chains take minutes; one heuristic chain",
    ),
    "bash models/checkpoints/train_table1.sh push": Cheap(
        None, "trains Table 1's push rows: hours on two cores"
    ),
}


def _normalised(command: str) -> str:
    return " ".join(command.split())


def readme_commands(text: str) -> list[str]:
    """The shell command lines of a markdown text's shell code blocks, in order.

    Args:
        text: Markdown.

    Returns:
        One entry per command: ``$``-prompted lines of console blocks, every other
        non-empty, non-comment line of bash/sh/shell blocks, continuation lines joined.
    """
    commands: list[str] = []
    for language, body in re.findall(r"^```([A-Za-z]*)[^\n]*\n(.*?)^```", text, flags=re.M | re.S):
        if language.lower() not in SHELL_LANGUAGES:
            continue
        lines = body.replace("\\\n", " ").splitlines()
        for line in lines:
            stripped = line.strip()
            if language.lower() == "console":
                if not stripped.startswith("$ "):
                    continue
                stripped = stripped[2:].strip()
            if stripped and not stripped.startswith("#"):
                commands.append(stripped)
    return commands


def _without_comment(command: str) -> str:
    # A trailing "  # ..." is documentation; a '#' inside quotes is not touched.
    return re.sub(r"\s+#(?=(?:[^\"']|\"[^\"]*\"|'[^']*')*$).*$", "", command)


COMMANDS = [_without_comment(command) for command in readme_commands(README.read_text())]


@pytest.fixture(scope="module", autouse=True)
def _fresh_scratch_folder():
    shutil.rmtree(ROOT / SCRATCH, ignore_errors=True)
    (ROOT / SCRATCH).mkdir(parents=True)
    yield


def _environment() -> dict[str, str]:
    environment = dict(os.environ)
    environment["PATH"] = f"{ROOT / '.venv' / 'bin'}{os.pathsep}{environment.get('PATH', '')}"
    environment["MUJOCO_GL"] = "egl"
    return environment


def test_the_readme_has_shell_commands_and_every_cheap_form_names_one_of_them():
    assert len(COMMANDS) >= 10, f"found only {len(COMMANDS)} commands in README.md"
    present = {_normalised(command) for command in COMMANDS}
    stale = sorted(key for key in CHEAP_FORMS if _normalised(key) not in present)
    assert stale == [], (
        "these CHEAP_FORMS entries of tests/docs/test_readme_commands.py name no README command "
        f"any more; remove or update them: {stale}"
    )


def test_the_command_extraction_reads_every_block_kind():
    text = (
        "```bash\nmake run   # a comment\n# only a comment\n\nexecutive a \\\n  --b c\n```\n"
        "```console\n$ executive d\noutput line\n```\n"
        "```yaml\nkey: value\n```\n"
        "```sh\nexecutive e\n```\n"
    )
    assert [_without_comment(c) for c in readme_commands(text)] == [
        "make run",
        "executive a    --b c",
        "executive d",
        "executive e",
    ]
    assert _without_comment('demo --x "a # b"  # note') == 'demo --x "a # b"'


def _test_id(index: int, command: str) -> str:
    words = command.replace(".venv/bin/", "").split()
    return f"{index:02d} " + " ".join(words[:3])


@pytest.mark.parametrize("command", COMMANDS, ids=[_test_id(i, c) for i, c in enumerate(COMMANDS)])
def test_the_readme_command_runs(command: str):
    cheap = CHEAP_FORMS.get(_normalised(command))
    if cheap is not None and cheap.command is None:
        pytest.skip(f"{command}: {cheap.reason}")
    to_run = cheap.command if cheap is not None else command
    timeout_s = cheap.timeout_s if cheap is not None else DEFAULT_TIMEOUT_S
    try:
        finished = subprocess.run(
            ["bash", "-c", to_run],
            cwd=ROOT,
            env=_environment(),
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(
            f"README command ran over {timeout_s} s: {command}\n"
            "give it a cheap form (small seeds or episodes, or --help) in CHEAP_FORMS of "
            "tests/docs/test_readme_commands.py",
            pytrace=False,
        )
    output = (finished.stdout + finished.stderr)[-4000:]
    assert finished.returncode == 0, (
        f"README command exited {finished.returncode}: {command}\n"
        + (f"(run as: {to_run})\n" if to_run != command else "")
        + output
    )


def test_the_readme_cell_example_validates(tmp_path):
    from executive.config.loading import load_cell

    section = README.read_text().split("## Writing a cell file", 1)[1]
    example = re.search(r"^```yaml\n(.*?)^```", section, flags=re.M | re.S)
    assert example is not None, "README.md's 'Writing a cell file' has no yaml block"
    (tmp_path / "catalog").symlink_to(ROOT / "cell_configs" / "catalog")
    cell = tmp_path / "example.yaml"
    cell.write_text(example.group(1))
    load_cell(cell)  # raises ConfigError, naming each bad field, if the example went stale
