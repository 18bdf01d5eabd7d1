"""Exception and warning hierarchy.

User-facing errors derive from :class:`SsaoPostError`; their ``str()`` is one line naming what
went wrong, where, and how to fix it. Anything else that escapes the library is a bug.
"""

from __future__ import annotations


class SsaoPostError(Exception):
    """Root of every error the library raises on purpose."""


class PathError(SsaoPostError):
    """An error about one file: ``path`` and a one-line ``message`` (what, and how to fix it)."""

    def __init__(self, path, message: str):
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")

    def __str__(self) -> str:  # OSError's str() would print errno tuples
        return f"{self.path}: {self.message}"

    def __reduce__(self):  # picklable, so batch worker processes can return it
        return (type(self), (self.path, self.message))


class InputError(PathError, OSError):
    """An input file cannot be opened, read or understood."""


class ChannelNotFoundError(InputError):
    """A role (colour, depth, normals) has no channel in the file."""


class OutputError(PathError, OSError):
    """An output cannot be written (exists, not writable, disk full...)."""


class OutputExistsError(OutputError, FileExistsError):
    """The output exists and overwriting was not asked for."""


class SettingsError(SsaoPostError, ValueError):
    """A setting is out of its allowed range. ``option`` names the user-facing option."""

    def __init__(self, option: str, value, allowed: str):
        self.option = option
        self.value = value
        self.allowed = allowed
        super().__init__(f"invalid {option}={value!r}: {allowed}")

    def __reduce__(self):
        return (type(self), (self.option, self.value, self.allowed))


class WorkerCrashError(PathError):
    """A batch worker process died (killed, out of memory, native crash) on this frame."""


class SsaoPostWarning(UserWarning):
    """A recoverable oddity in the input, repaired and reported (e.g. normals reconstructed)."""
