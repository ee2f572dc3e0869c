"""Exceptions. Every error a user can cause is an `InputError` with one clear line."""

from __future__ import annotations

from pathlib import Path


class FallguardError(Exception):
    """Base class of all fallguard errors."""


class InputError(FallguardError):
    """Bad input: names the file or field and the problem in one line.

    Parameters
    ----------
    source : str or Path
        The file, folder, topic or field the problem is in.
    problem : str
        What is wrong, in a few words.
    """

    def __init__(self, source: str | Path, problem: str) -> None:
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")
