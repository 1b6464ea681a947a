"""The library's own error type for bad inputs.

Every reader raises :class:`InputError` (or a subclass) for a malformed, unsupported or unsafe input,
naming the file and the problem, so batch stages can quarantine the item with that reason and go on.
Any other exception escaping a reader is a bug.
"""

from __future__ import annotations


class InputError(ValueError):
    """A bad input: ``source`` names the file (or archive member), ``problem`` says what is wrong."""

    def __init__(self, source: str, problem: str) -> None:
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")


class NotBeatSaberError(InputError):
    """A recording of another application (e.g. Tilt Brush) offered to a Beat Saber reader."""
