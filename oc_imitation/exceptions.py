"""Exception hierarchy of oc-imitation.

Every error a user can cause with a file, a flag or a config is an :class:`InputError`;
the command line prints it as one line (``path: problem``) and exits with code 2.
Numerical failures that are not the user's fault are :class:`SolverError`.
"""

from __future__ import annotations

import os


class OcImitationError(Exception):
    """Base class of every error raised by oc-imitation."""


class InputError(OcImitationError, ValueError):
    """A file, flag or value given by the user is unusable.

    Parameters
    ----------
    path : str or path-like or None
        The file (or flag) at fault; printed first.
    message : str
        What is wrong and, where possible, what to do about it.
    line : int, optional
        1-based line number in ``path`` where the problem is.
    """

    def __init__(self, path: str | os.PathLike | None, message: str, line: int | None = None):
        self.path = None if path is None else os.fspath(path)
        self.message = message
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        """Return ``path[:line]: message``, the one line the command line prints."""
        where = self.path if self.path is not None else "input"
        if self.line is not None:
            where = f"{where}:{self.line}"
        return f"{where}: {self.message}"


class DemonstrationError(InputError):
    """A demonstration folder, CSV file or ``signals.toml`` is malformed."""


class ConfigError(InputError):
    """A task config in ``problems/`` (or given by path) is malformed."""


class ModelFileError(InputError):
    """A model file is truncated, corrupted, of another format or of another version."""


class RobotError(InputError):
    """A URDF does not parse or lacks a requested end effector."""


class BackendError(InputError):
    """An unknown or uninstalled solver backend was requested."""


class StepDataError(InputError):
    """The data of a control step are unusable.

    Mismatched shapes, NaN or inf, a negative weight, or bounds that leave no step (``lower >
    upper``). ``path`` names the argument.
    """


class InputWarning(UserWarning):
    """Something in the input was skipped or set aside, and the command went on.

    A non-regular or unreadable demo file, an outlying value. The command line prints each as one
    ``oc-imitation: warning: ...`` line on stderr.
    """


class DependencyError(OcImitationError, ImportError):
    """An installed library is outside the versions oc-imitation supports.

    E.g. hmmlearn, whose private hooks it extends. The command line prints it as one line,
    exit 1: the environment is at fault, not the input.
    """


class SolverError(OcImitationError, RuntimeError):
    """A QP solver failed on a step (never silently returns ``None``).

    Parameters
    ----------
    backend : str
        Name of the backend that failed.
    step : int or None
        Index of the control step, when known.
    detail : str
        The solver's own status.
    """

    def __init__(self, backend: str, detail: str, step: int | None = None):
        self.backend = backend
        self.step = step
        self.detail = detail
        where = f" at step {step}" if step is not None else ""
        super().__init__(f"backend {backend!r} failed{where}: {detail}")
