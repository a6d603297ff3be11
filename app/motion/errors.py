"""Errors raised by the motion core.

Every error is a :class:`MotionError`, itself a :class:`ValueError`, so callers can catch
one type for "this input is not valid motion". Messages say what is wrong and where.
"""

from __future__ import annotations

__all__ = ["MotionError", "BVHError", "ShapeError", "SkeletonMismatch"]


class MotionError(ValueError):
    """Base class of every error raised on purpose by :mod:`app.motion`."""


class BVHError(MotionError):
    """Malformed or unsupported BVH text.

    Parameters
    ----------
    message : str
        What is wrong, without the line prefix.
    line : int or None
        1-based line number of the problem, or None when it concerns the whole file.

    Examples
    --------
    >>> str(BVHError("expected CHANNELS, found OFFSET", line=14))
    'line 14: expected CHANNELS, found OFFSET'
    >>> BVHError("empty text").line is None
    True
    """

    def __init__(self, message: str, line: int | None = None) -> None:
        self.line = line
        self.reason = message
        super().__init__(f"line {line}: {message}" if line is not None else message)

    def __reduce__(self):  # keep pickling (e.g. through joblib) working
        return (type(self), (self.reason, self.line))


class ShapeError(MotionError):
    """An array has the wrong shape, dtype or non-finite values."""


class SkeletonMismatch(MotionError):
    """Two motions (or a pose array and a motion) do not share a compatible skeleton."""
