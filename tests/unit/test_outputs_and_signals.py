"""Nothing is lost: outputs checked before any work, written atomically with ordinary modes,
locked against a second process, and a stopped run that still reports (no simulator here:
the work a verb would start is replaced by a sentinel that fails the test if reached)."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from executive import cli

ROOT = Path(__file__).resolve().parents[2]
CELL = str(ROOT / "cell_configs" / "shelf_035.yaml")

# Where each verb's work starts (simulator, dataset, training, ...): reaching it fails.
WORK = {
    "run": "executive.cell.run.run_tree_trials",
    "skill": "executive.cell.open.open_cell",
    "perceive": "executive.perceive.command_perceive",
    "eval-dynamics": "models.dynamics.dataset.load_dataset",
    "train": "models.dynamics.training.train",
    "collect": "executive.collect.collect",
    "tree": "executive.tree.compiler.compile_tree",
    "demo": "executive.demonstration_recording.record_demonstration",
    "bench": "executive.cell.control_benchmark.run_control",
}


def _forbid_work(monkeypatch, verb: str) -> None:
    module, name = WORK[verb].rsplit(".", 1)

    def started(*args, **kwargs):
        raise AssertionError(f"{verb}: the work started before the outputs were checked")

    monkeypatch.setattr(f"{module}.{name}", started)


def _main(capsys, argv: list[str]) -> tuple[int, list[str], str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.err.strip().splitlines(), captured.out


@pytest.fixture()
def places(tmp_path):
    folder = tmp_path / "existing_folder"
    folder.mkdir()
    plain = tmp_path / "plain_file"
    plain.write_text("not a folder\n")
    return {
        "dir": str(folder),
        "file": str(plain),
        "under_file": str(plain / "out.json"),
        "under_file_png": str(plain / "figure.png"),
    }


BAD_OUTPUTS = [
    ("run", ["run", CELL, "--report", "{dir}"], "--report", "{dir}"),
    ("run", ["run", CELL, "--trials", "20", "--log", "{under_file}"], "--log", "{under_file}"),
    ("run", ["run", CELL, "--video", "{dir}"], "--video", "{dir}"),
    ("skill", ["skill", CELL, "--skill", "push", "--heuristic", "--report", "{dir}"], "--report", "{dir}"),
    ("perceive", ["perceive", CELL, "--report", "{dir}"], "--report", "{dir}"),
    ("perceive", ["perceive", CELL, "--save-images", "{file}"], "--save-images", "{file}"),
    (
        "eval-dynamics",
        ["eval-dynamics", "--skill", "push", "--data", "d", "--report", "{dir}"],
        "--report",
        "{dir}",
    ),
    (
        "eval-dynamics",
        ["eval-dynamics", "--skill", "push", "--data", "d", "--figure", "{under_file_png}"],
        "--figure",
        "{under_file_png}",
    ),
    (
        "eval-dynamics",
        ["eval-dynamics", "--skill", "push", "--data", "d", "--record", "{dir}"],
        "--record",
        "{dir}",
    ),
    (
        "train",
        ["train", "--skill", "push", "--model", "ours", "--data", "d", "--out", "{dir}"],
        "--out",
        "{dir}",
    ),
    ("collect", ["collect", "--skill", "push", "--out", "{file}"], "--out", "{file}"),
    ("tree", ["tree", CELL, "--format", "png", "--out", "{dir}"], "--out", "{dir}"),
    (
        "demo",
        ["demo", "record", CELL, "--push", "x_m=0,y_m=-0.15,d_m=0.08", "--out", "{dir}"],
        "--out",
        "{dir}",
    ),
    ("bench", ["bench", "control", CELL, "--report", "{dir}"], "--report", "{dir}"),
]


@pytest.mark.parametrize(
    ("verb", "argv", "flag", "path"), BAD_OUTPUTS, ids=[f"{c[0]} {c[2]}" for c in BAD_OUTPUTS]
)
def test_a_bad_output_path_is_exit_2_in_one_line_before_any_work(
    capsys, monkeypatch, places, verb, argv, flag, path
):
    _forbid_work(monkeypatch, verb)
    code, errors, _ = _main(capsys, [part.format(**places) for part in argv])
    assert code == 2
    assert len(errors) == 1, errors
    assert flag in errors[0] and path.format(**places) in errors[0], errors


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in a read-only folder")
def test_a_read_only_folder_is_exit_2_before_any_work(capsys, monkeypatch, tmp_path):
    _forbid_work(monkeypatch, "run")
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        code, errors, _ = _main(capsys, ["run", CELL, "--report", str(folder / "run.json")])
    finally:
        folder.chmod(0o755)
    assert code == 2 and len(errors) == 1 and "--report" in errors[0] and "cannot write" in errors[0]


def test_an_unwritable_folder_is_found_by_trying_not_by_the_permission_bits(monkeypatch, tmp_path):
    """Root passes ``os.access`` where it cannot create a file (e.g. /sys): the check tries."""
    from executive.commands.common import Output, output_problem

    real_open = os.open

    def refused(path, flags, mode=0o777, **kwargs):
        if Path(path).parent == tmp_path and flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied")
        return real_open(path, flags, mode, **kwargs)

    monkeypatch.setattr(os, "open", refused)
    problem = output_problem(Output("--report", tmp_path / "run.json"))
    assert (
        problem == f"error: --report: {tmp_path / 'run.json'}: cannot write in {tmp_path} (Permission denied)"
    )


def test_the_same_path_for_report_and_log_is_refused(capsys, monkeypatch, tmp_path):
    _forbid_work(monkeypatch, "run")
    same = str(tmp_path / "out" / "run.json")
    code, errors, _ = _main(capsys, ["run", CELL, "--report", same, "--log", same])
    assert code == 2 and len(errors) == 1
    assert "--report" in errors[0] and "--log" in errors[0] and "same path" in errors[0]


def test_a_seed_range_past_2_to_the_32_is_refused_before_any_work(capsys, monkeypatch):
    _forbid_work(monkeypatch, "run")
    code, errors, _ = _main(capsys, ["run", CELL, "--seed", "4294967295", "--trials", "2"])
    assert code == 2 and len(errors) == 1
    assert "--seed" in errors[0] and "4294967296" in errors[0]


def test_empty_skill_params_are_refused_not_run_as_the_heuristic(capsys, monkeypatch):
    _forbid_work(monkeypatch, "skill")
    code, errors, _ = _main(capsys, ["skill", CELL, "--skill", "push", "--params", ""])
    assert code == 2 and len(errors) == 1 and "--params" in errors[0]


# -- atomic writes, modes ------------------------------------------------------------------


@pytest.fixture()
def umask_027():
    previous = os.umask(0o027)
    yield
    os.umask(previous)


def test_reports_and_logs_get_0644_less_the_umask(tmp_path, umask_027):
    from executive.cell.report import write_json_atomically
    from executive.tree.run_log import RunLog

    write_json_atomically(tmp_path / "report.json", {"success": True})
    log = RunLog(tmp_path / "run.jsonl")
    log.write({"event": "start"})
    log.close()
    assert (tmp_path / "report.json").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "run.jsonl").stat().st_mode & 0o777 == 0o640
    assert json.loads((tmp_path / "report.json").read_text()) == {"success": True}


def test_the_run_log_takes_its_name_only_when_closed(tmp_path):
    from executive.tree.run_log import RunLog, read_log

    path = tmp_path / "logs" / "run.jsonl"
    log = RunLog(path)
    log.write(
        {"event": "start", "cell": "c", "seed": 0, "mode": "heuristic", "tree": "", "wall_clock": "now"}
    )
    assert not path.exists()  # a run killed now leaves no half-written log under the name
    assert len(list(path.parent.glob(".run.jsonl.*.tmp"))) == 1  # its lines are kept there
    log.write({"event": "end", "tick": 1, "wall_s": 0.0, "status": "SUCCESS", "success": True})
    log.close()
    log.close()  # idempotent
    assert [record["event"] for record in read_log(path)] == ["start", "end"]
    assert not list(path.parent.glob(".*.tmp"))


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path):
    from executive.cell.report import atomic_output

    path = tmp_path / "figure.png"
    path.write_bytes(b"previous")
    with pytest.raises(RuntimeError), atomic_output(path) as temporary:
        assert temporary.parent == tmp_path and temporary.suffix == ".png"
        temporary.write_bytes(b"half")
        raise RuntimeError("the writer crashed")
    assert path.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure.png"]


# -- locks -----------------------------------------------------------------------------------


def _finished_report(seed: int, *, interrupted=None, success: bool = True) -> dict:
    return {
        "report_version": 1,
        "success": success,
        "seed": seed,
        "cell": "shelf_035",
        "duration_s": 0.1,
        "objects": [],
        "steps": [],
        "operator_request": None,
        "interrupted": interrupted,
        "notes": [],
    }


def test_a_path_another_process_holds_is_refused(capsys, monkeypatch, tmp_path):
    _forbid_work(monkeypatch, "run")
    report = tmp_path / "run.json"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, sys, time\n"
            f"lock = open({str(report) + '.lock'!r}, 'w')\n"
            "fcntl.flock(lock, fcntl.LOCK_EX)\n"
            "print('held', flush=True)\n"
            "time.sleep(30)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        code, errors, _ = _main(capsys, ["run", CELL, "--report", str(report)])
    finally:
        holder.kill()
        holder.wait()
    assert code == 2 and len(errors) == 1
    assert "--report" in errors[0] and str(report) in errors[0] and "in use" in errors[0]


def test_the_lock_is_held_while_the_run_works_and_removed_at_the_end(capsys, monkeypatch, tmp_path):
    report, log = tmp_path / "run.json", tmp_path / "run.jsonl"
    (tmp_path / "run.jsonl.lock").write_text("a lock file a killed process left: blocks nobody\n")
    seen = {}

    def run_tree_trials(cell, seeds, options):
        for path in (report, log):
            handle = os.open(f"{path}.lock", os.O_RDWR)
            try:
                with pytest.raises(BlockingIOError):
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                seen[path.name] = True
            finally:
                os.close(handle)
        return [_finished_report(seeds[0])]

    monkeypatch.setattr("executive.cell.run.run_tree_trials", run_tree_trials)
    code, errors, _ = _main(capsys, ["run", CELL, "--report", str(report), "--log", str(log)])
    assert code == 0, errors
    assert seen == {"run.json": True, "run.jsonl": True}
    assert not list(tmp_path.glob("*.lock"))
    assert json.loads(report.read_text())["seed"] == 0


# -- stopping a run ----------------------------------------------------------------------------


def test_an_interrupted_trial_is_named_at_the_top_and_not_counted():
    from executive.cell.report import trials_report

    where = {"node": "push: execute push (<= 10 s)", "step": "push", "tick": 7}
    reports = [
        _finished_report(3),
        _finished_report(4, success=False),
        _finished_report(5, interrupted=where, success=False),
    ]
    payload = trials_report(reports, [3, 4, 5, 6])
    assert next(iter(payload)) == "interrupted"
    assert payload["interrupted"] == {"seed": 5, **where}
    assert payload["trials"] == reports and payload["finished"] == 2 and payload["success_rate"] == 0.5
    between = trials_report(reports[:2], [3, 4, 5])  # stopped after a trial ended
    assert between["interrupted"] == {"seed": 5, "node": None, "step": None, "tick": None}
    assert trials_report(reports[:2])["interrupted"] is None


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_trials_writes_the_report_and_exits_128_plus_it(
    capsys, monkeypatch, tmp_path, signum, code
):
    report = tmp_path / "trials.json"
    where = {"node": "push: execute push (<= 10 s)", "step": "push", "tick": 7}

    def run_tree_trials(cell, seeds, options):
        first = _finished_report(seeds[0])
        options.on_report(first)
        os.kill(os.getpid(), signum)  # a supervisor's stop (or Ctrl-C) during the second trial
        assert options.stop_event.wait(5), "the signal did not request a stop"
        second = _finished_report(seeds[1], interrupted=where, success=False)
        options.on_report(second)
        return [first, second]

    def unhandled(signum, frame):
        raise RuntimeError("executive run left SIGTERM to its default action (the process dies)")

    monkeypatch.setattr("executive.cell.run.run_tree_trials", run_tree_trials)
    previous = signal.signal(signal.SIGTERM, unhandled)
    try:
        exit_code, _, out = _main(
            capsys, ["run", CELL, "--trials", "3", "--seed", "10", "--report", str(report)]
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert exit_code == code
    payload = json.loads(report.read_text())
    assert next(iter(payload)) == "interrupted" and payload["interrupted"] == {"seed": 11, **where}
    assert [t["seed"] for t in payload["trials"]] == [10, 11]
    assert payload["finished"] == 1 and payload["success_rate"] == 1.0
    assert "interrupted: seed 11 in push: execute push" in out


# -- stopping a plan ---------------------------------------------------------------------------


class _Space:
    names = ("a", "b")


class _Problem:
    space = _Space()


def _counting_costs(monkeypatch, after_first=None):
    """Replaces the planner's cost with a quadratic; ``after_first`` runs after batch 1."""
    import models.planning.planner as planner

    batches = []

    def costs(model, problem, normalised, cache=None):
        batches.append(len(normalised))
        if len(batches) == 1 and after_first is not None:
            after_first()
        return (normalised**2).sum(-1)

    monkeypatch.setattr(planner, "candidate_costs", costs)
    return batches


def test_a_plan_stops_between_batches_when_its_stop_flag_is_set(monkeypatch):
    from models.planning.optimisers import Budget
    from models.planning.planner import PlanStopped, plan

    stop = threading.Event()
    batches = _counting_costs(monkeypatch, after_first=stop.set)
    with pytest.raises(PlanStopped):
        plan(
            torch.nn.Linear(1, 1),
            _Problem(),
            optimiser="random_shooting",
            budget=Budget(samples=1000),
            stop=stop,
        )
    assert batches == [100]  # of 10: it stopped before the second


def test_a_plan_in_a_tree_planning_thread_stops_on_the_threads_flag(monkeypatch):
    from executive.tree.skill_leaves import start_in_thread, wait_for_abandoned_plans
    from models.planning.optimisers import Budget
    from models.planning.planner import PlanStopped, plan

    stop = threading.Event()
    batches = _counting_costs(monkeypatch, after_first=stop.set)
    budget = Budget(samples=1000, iterations=10)
    future = start_in_thread(
        lambda: plan(torch.nn.Linear(1, 1), _Problem(), optimiser="cem", budget=budget),
        name="plan test",
        stop_event=stop,
    )
    assert isinstance(future.exception(timeout=10), PlanStopped)
    assert batches == [100]
    assert wait_for_abandoned_plans(timeout_s=1.0) == 0


def test_preempting_a_plan_leaf_sets_its_stop_flag_and_the_wait_returns_at_once():
    from py_trees.common import Status

    from executive.tree import compile_tree
    from executive.tree.skill_leaves import wait_for_abandoned_plans
    from tests.unit.tree_fakes import PUSH_BOUNDS, FakeRobot, FakeServices, build_tree, cell_config, node

    saw = {}

    class SlowPlanner(FakeServices):
        def plan(self, request, scene, seed):
            flag = getattr(threading.current_thread(), "stop_event", None)
            if flag is None:  # no flag to check: a plan that runs to its time limit
                time.sleep(3)
                saw["stopped"] = False
            else:
                saw["stopped"] = flag.wait(30)  # a 30 s plan that checks its flag
            raise RuntimeError("stopped")

    config = cell_config([{"skill": "push", "bounds": PUSH_BOUNDS, "max_duration_s": 10}])
    tree = build_tree(compile_tree(config, mode="planned"), SlowPlanner(FakeRobot()))
    tree.tick()
    leaf = node(tree.root, "push: plan push [planner]")
    assert leaf.status == Status.RUNNING
    tree.root.stop(Status.INVALID)  # what the runner does on Ctrl-C / SIGTERM
    started = time.monotonic()
    wait_for_abandoned_plans(timeout_s=30)
    assert time.monotonic() - started < 2.0
    assert saw == {"stopped": True}


def _sleepy_costs(model, problem, normalised, cache=None):
    """A worker's cost that takes ``normalised[0, 0]`` seconds (the worker is forked with it)."""
    time.sleep(float(normalised[0, 0]))
    return normalised.sum(-1)


def test_a_pool_wait_ends_at_once_on_stop_and_the_pool_stays_in_step(monkeypatch):
    import models.planning.costs as costs
    from models.planning.rollout_pool import RolloutPool, RolloutPoolStopped

    monkeypatch.setattr(costs, "candidate_costs", _sleepy_costs)  # the forked worker imports this
    model, problem = torch.nn.Linear(1, 1), {"a plan": 1}
    with RolloutPool(1, start_method="fork") as pool:
        pool.wait_ready()
        asked = time.monotonic()
        with pytest.raises(RolloutPoolStopped):
            pool.costs(model, problem, torch.full((2, 2), 1.5), stop=lambda: time.monotonic() > asked + 0.2)
        assert time.monotonic() - asked < 1.0
        fresh = torch.tensor([[0.0, 1.0], [0.0, 2.0]])
        assert torch.equal(pool.costs(model, problem, fresh), fresh.sum(-1))  # not the stale reply
        with pytest.raises(RolloutPoolStopped):
            pool.costs(model, problem, torch.full((2, 2), 20.0), stop=lambda: True)
        closing = time.monotonic()
        pool.close()  # its worker is busy for 20 s: killed, not waited for
        assert time.monotonic() - closing < 1.5
        assert not pool._processes[0].is_alive()


def test_sigterm_stops_a_training_cleanly_and_resume_finishes_it(tmp_path):
    """A supervisor's stop during ``executive train``: one line, exit 143, no temporary and no
    lock left, the previous checkpoint untouched, the resume file kept; ``--resume`` ends the
    same training."""
    from tests.unit.test_no_tracebacks import _dataset

    data = _dataset(tmp_path / "data", episodes=10)
    out = tmp_path / "push.pt"
    out.write_bytes(b"the previous checkpoint")
    command = [sys.executable, "-m", "executive.cli", "train", "--skill", "push", "--model", "ours",
               "--data", str(data), "--out", str(out), "--steps", "100000", "--hidden", "8",
               "--particle-layout", "uniform"]  # fmt: skip
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    resume = tmp_path / "push.resume.pt"
    deadline = time.monotonic() + 300  # a hang guard only: the first epoch takes a second or so
    while not resume.exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.1)
    assert resume.exists(), process.communicate()[1]
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 143, stderr
    assert "terminated" in stderr.splitlines() and "Traceback" not in stderr  # (the rest: its progress bar)
    assert out.read_bytes() == b"the previous checkpoint"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "push.pt", "push.resume.pt"]
    steps_done = torch.load(resume, weights_only=True)["steps"]
    finished = subprocess.run(
        [*command[:-6], "--steps", str(steps_done + 4), "--hidden", "8", "--particle-layout", "uniform", "--resume"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert finished.returncode == 0, finished.stderr
    assert json.loads(out.with_suffix(".json").read_text())["steps"] == steps_done + 4
    assert not resume.exists()
