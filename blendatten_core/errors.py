"""The one error type for bad input files, shared by every reader and the CLI."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """A file (or command-line value) that cannot be used, with the reason.

    ``str(error)`` is the one line the CLI prints: ``<file>: <problem>``.
    """

    def __init__(self, source: str | Path | None, problem: str):
        self.source = None if source is None else str(source)
        self.problem = problem
        super().__init__(problem if source is None else f"{source}: {problem}")


class NoRateError(InputError):
    """A clip's file does not say its frame rate: the caller gives one (``--rate``, or the
    GUI's field for files without one)."""


class SetupError(RuntimeError):
    """The machine lacks something a command needs (an EGL driver, the GUI extras); the message
    says what to install."""
