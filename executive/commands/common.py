"""What the verbs share: exit codes, argument types, reporting a bad cell file, and claiming
the output paths before any work starts (:func:`claim_outputs`)."""

from __future__ import annotations

import argparse
import contextlib
import errno
import fcntl
import math
import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from executive.config.loading import ConfigError, LoadedCell, load_cell

EXIT_SUCCESS, EXIT_TASK_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGINT, EXIT_SIGTERM = 128 + signal.SIGINT, 128 + signal.SIGTERM  # 130, 143: as shells report
SEED_LIMIT = 2**32  # scene seeds lie in 0..SEED_LIMIT-1 (numpy's)


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= value < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be within 0..{SEED_LIMIT - 1}, got {value}")
    return value


def positive_int(text: str) -> int:
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def positive_seconds(text: str) -> float:
    """A duration in seconds: a finite number above 0 (not nan, inf or a negative)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds above 0, got {text!r}")
    return value


def print_problems(error: ConfigError) -> None:
    for line in error.problems:
        print(f"error: {error.source}: {line}", file=sys.stderr)


def load_supported_cell(path: Path) -> LoadedCell | None:
    """The validated cell this build can run, or None after printing why not (exit 2)."""
    from executive.cell.open import UnsupportedCellError, check_supported

    try:
        cell = load_cell(path)
        check_supported(cell)
    except ConfigError as error:
        print_problems(error)
        return None
    except UnsupportedCellError as error:
        print(f"error: {path}: {error}", file=sys.stderr)
        return None
    return cell


@contextlib.contextmanager
def stop_on_signals(stop):
    """SIGINT and SIGTERM set ``stop`` (a :class:`threading.Event`) while inside; yields the
    list of the signals received (in order); the previous handlers are restored on exit."""
    received: list[int] = []

    def request_stop(signum, frame) -> None:
        received.append(signum)
        stop.set()

    previous = {signum: signal.signal(signum, request_stop) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def exit_code_of_signal(signum: int) -> int:
    """The exit code of a command a signal stopped: 128 + its number (130 SIGINT, 143 SIGTERM)."""
    return 128 + int(signum)


def running_as_the_command() -> bool:
    """Whether this process is the ``executive`` command (its console script, or
    ``python -m executive.cli``), not a program calling :func:`executive.cli.main` (a test)."""
    program = sys.modules.get("__main__")
    spec = getattr(program, "__spec__", None)
    if spec is not None and spec.name == "executive.cli":
        return True
    return getattr(getattr(program, "main", None), "__module__", None) == "executive.cli"


def exit_now_if_the_command(code: int) -> None:
    """Ends the process with ``code`` at once (``os._exit``, after flushing stdout and stderr)
    when it is the ``executive`` command (:func:`running_as_the_command`); else returns.

    For a verb a signal stopped, once every output is written, closed and unlocked: the
    interpreter's teardown (torch, the simulator) takes 1-2 s on a busy 2-core machine,
    which a person who pressed Ctrl-C, or a supervisor's stop timeout, would wait for.
    """
    if not running_as_the_command():
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


@dataclass(frozen=True)
class Output:
    """One output path of a verb.

    Attributes:
        flag: The option that names it (for the messages), e.g. ``--report``.
        path: The path, or None where the option was not given (nothing to check).
        directory: A folder of files (``collect --out``), not a file.
        lock: Hold an exclusive lock on ``PATH.lock`` while the verb runs, so a second
            process given the same path refuses (exit 2) instead of replacing the file.
    """

    flag: str
    path: Path | None
    directory: bool = False
    lock: bool = True


def output_problem(output: Output) -> str | None:
    """Why ``output.path`` cannot be written, in one line naming the flag and the path, or None.

    Checks, without writing the output itself: a file path must not be an existing
    directory (or another non-regular file, e.g. a device, which a rename would replace); a
    directory path must not be an existing file; every existing folder on the way must be a
    folder; the missing ones are created (as the writers do anyway), and the nearest folder
    must take a new file (a probe, created and removed: a read-only or unwritable folder).
    """
    path = output.path
    if path is None:
        return None
    where = f"error: {output.flag}: {path}"
    try:
        problem = _existing_path_problem(output, where)
    except OSError as error:  # NB: a name too long for the file system, a loop of symlinks
        return f"{where}: cannot use this path ({error.strerror})"
    if problem is not None:
        return problem
    folder = path if output.directory else path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        return f"{where}: cannot create the folder {folder} ({error.strerror})"
    from executive.tree.run_log import temporary_beside

    try:  # a file's probe is named as the writers name its temporary (the longest name they use)
        handle, probe = (
            temporary_beside(folder / "write-check")
            if output.directory
            else temporary_beside(path, suffix=f".tmp{path.suffix}")
        )
    except OSError as error:
        return f"{where}: cannot write in {folder} ({error.strerror})"
    os.close(handle)
    probe.unlink(missing_ok=True)
    return None


def _existing_path_problem(output: Output, where: str) -> str | None:
    """What is already at ``output.path`` or on the way to it that rules it out, or None.

    Raises:
        OSError: The path cannot even be looked at (a name too long for the file system).
    """
    path = output.path
    if output.directory:
        if path.exists() and not path.is_dir():
            return f"{where} is a file, not a folder"
        folder = path
    else:
        if path.is_dir():
            return f"{where} is a directory; give a file path"
        if path.exists() and not path.is_file():
            return f"{where} is not a regular file"
        folder = path.parent
    for ancestor in [folder, *folder.parents]:
        if ancestor.exists() or ancestor.is_symlink():
            if not ancestor.is_dir():
                return f"{where}: {ancestor} is a file, not a folder"
            break
    return None


def lock_path_of(path: Path) -> Path:
    """The lock file of an output path: ``PATH.lock`` beside it."""
    return path.with_name(f"{path.name}.lock")


class OutputLock:
    """An exclusive ``fcntl.flock`` on ``PATH.lock``, held until :meth:`release` (which removes
    the lock file). The kernel drops the lock when the process dies, so a lock file a killed
    process left behind blocks nobody.

    Raises:
        BlockingIOError: Another process holds it.
    """

    def __init__(self, path: Path):
        self.path = lock_path_of(path)
        while True:
            handle = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                os.close(handle)
                if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                    raise BlockingIOError(error.errno, "in use") from None
                raise
            # The holder before us may have removed the file after we opened it: ours is
            # then an orphan nobody else would lock; take the lock on the file now there.
            try:
                current = os.stat(self.path)
            except FileNotFoundError:
                os.close(handle)
                continue
            mine = os.fstat(handle)
            if (current.st_dev, current.st_ino) != (mine.st_dev, mine.st_ino):
                os.close(handle)
                continue
            self._handle: int | None = handle
            os.ftruncate(handle, 0)
            os.write(handle, f"{os.getpid()}\n".encode())
            return

    def release(self) -> None:
        """Removes the lock file, then releases the lock (idempotent)."""
        if self._handle is None:
            return
        self.path.unlink(missing_ok=True)  # while still held: see __init__
        os.close(self._handle)
        self._handle = None


def claim_outputs(*outputs: Output) -> contextlib.ExitStack | None:
    """Checks every output path before any work starts and locks them; None after printing one
    line per problem to stderr (the verb exits 2).

    Refuses a path that cannot be written (:func:`output_problem`), one path given to two
    flags, and a path another process holds (its ``PATH.lock``). Use the result as a
    context manager: leaving it releases the locks and removes their files.
    """
    given = [output for output in outputs if output.path is not None]
    problems = [problem for problem in map(output_problem, given) if problem is not None]
    seen: dict[Path, Output] = {}
    for output in given:
        key = Path(os.path.realpath(output.path))
        if key in seen:
            first = seen[key]
            problems.append(f"error: {first.flag} and {output.flag} are the same path: {output.path}")
        else:
            seen[key] = output
    if problems:
        for line in problems:
            print(line, file=sys.stderr)
        return None
    stack = contextlib.ExitStack()
    for output in given:
        if not output.lock or output.directory:
            continue
        try:
            lock = OutputLock(output.path)
        except BlockingIOError:
            stack.close()
            print(
                f"error: {output.flag}: {output.path} is in use by another process "
                f"(it holds {lock_path_of(output.path)})",
                file=sys.stderr,
            )
            return None
        except OSError as error:
            stack.close()
            print(f"error: {output.flag}: {output.path}: cannot lock it ({error.strerror})", file=sys.stderr)
            return None
        stack.callback(lock.release)
    return stack
