"""The one error hierarchy of tograsp.

Every error raised on purpose by the library derives from :class:`ToGraspError`.
Messages follow one shape, built by :func:`describe`: what was expected, what
arrived, and how to fix it, so that a user reading a traceback knows what to do
without opening the source.
"""

from __future__ import annotations

__all__ = [
    "ToGraspError",
    "InputError",
    "ConfigError",
    "FileFormatError",
    "BackendNotFoundError",
    "BackendUnavailableError",
    "ModelReplyError",
    "ExecutionError",
    "WorkspaceError",
    "describe",
]


def describe(what: str, expected: str, got: object, fix: str | None = None) -> str:
    """Build an error message in the library's standard shape.

    Parameters
    ----------
    what : str
        The name of the thing that is wrong (an argument, a field, a file).
    expected : str
        What a valid value looks like.
    got : object
        What arrived; formatted with ``str`` and shortened to 200 characters.
    fix : str, optional
        How to fix it.

    Returns
    -------
    str
        ``"<what>: expected <expected>, got <got>. <fix>"``.
    """
    got_text = str(got)
    if len(got_text) > 200:
        got_text = got_text[:197] + "..."
    message = f"{what}: expected {expected}, got {got_text}."
    if fix:
        message += f" {fix}"
    return message


class ToGraspError(Exception):
    """Root of every error that tograsp raises on purpose."""


class InputError(ToGraspError, ValueError):
    """An argument, array or record does not have the shape, frame, unit or range required."""


class ConfigError(InputError):
    """A configuration mapping or TOML file has unknown keys or values of the wrong type."""


class FileFormatError(InputError):
    """A file does not follow the layout its reader expects."""


class BackendNotFoundError(ToGraspError, LookupError):
    """No backend of that name is registered for the stage kind."""


class BackendUnavailableError(ToGraspError, ImportError):
    """A backend is registered but its optional dependencies are not installed."""


class ModelReplyError(ToGraspError):
    """A model (VLM, LLM) reply failed validation against the expected schema."""


class ExecutionError(ToGraspError, RuntimeError):
    """Executing a grasp on a robot or in the simulator failed."""


class WorkspaceError(InputError):
    """A pose lies outside the configured workspace and must not leave the library."""
