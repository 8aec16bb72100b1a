"""The optional ``rl`` extra: importing gymnasium and stable-baselines3, or one line saying how.

Only this package needs them; ``pip install -e '.[rl]'`` (or ``make setup``) installs them.
"""

from __future__ import annotations

import importlib
from types import ModuleType

INSTALL_HINT = "pip install -e '.[rl]'"
EXTRA_PACKAGES = {"gymnasium": "gymnasium", "stable_baselines3": "stable-baselines3"}


class MissingExtraError(ImportError):
    """A package of the ``rl`` extra is not installed (the message is one line)."""


def require(module_name: str) -> ModuleType:
    """Imports ``module_name`` (``gymnasium``, ``stable_baselines3`` or one of their modules).

    Raises:
        MissingExtraError: Its distribution is not installed; the message names
            ``pip install -e '.[rl]'``.
    """
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        top = (error.name or module_name).split(".")[0]
        if top not in EXTRA_PACKAGES:
            raise
        raise MissingExtraError(
            f"the RL tools need {EXTRA_PACKAGES[top]}, which is not installed: {INSTALL_HINT}"
        ) from None


def check_installed() -> None:
    """Raises :class:`MissingExtraError` unless every package of the extra imports."""
    for module_name in EXTRA_PACKAGES:
        require(module_name)
