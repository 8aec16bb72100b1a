"""What the verbs share: exit codes, argument types, reporting a bad cell file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.config.loading import ConfigError, LoadedCell, load_cell

EXIT_SUCCESS, EXIT_TASK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be within 0..{2**32 - 1}, got {value}")
    return value


def positive_int(text: str) -> int:
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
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
