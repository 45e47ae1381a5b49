"""Errors a user can act on. Each names the file, the problem and, where known, the frame."""

from __future__ import annotations


class RetargetError(Exception):
    """Base class: the message is meant for the user, never a traceback."""


class InputError(RetargetError):
    """Bad input data (file, bag, request). ``source`` and ``frame`` locate the problem."""

    def __init__(self, problem: str, source: str | None = None, frame: int | None = None):
        self.problem = problem
        self.source = source
        self.frame = frame
        where = []
        if source:
            where.append(str(source))
        if frame is not None:
            where.append(f"frame {frame}")
        super().__init__(f"{': '.join(where)}: {problem}" if where else problem)


class ConfigError(RetargetError):
    """A config file (robot, human, gains) is missing a key or has a bad value."""


class MotionInfeasibleError(RetargetError):
    """A motion cannot be followed within the robot's limits (reported, never silently clipped)."""
