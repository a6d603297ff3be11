"""The core data model: :class:`Joint`, :class:`Skeleton` and :class:`Motion`.

Conventions (see ``docs/core.md``): joints are stored in file (depth-first) order, so a
joint's parent always has a smaller index and the root has parent ``-1``. Rotations are
local exponential maps (axis * angle, radians), translations are local (the joint's
position in its parent's frame: the position channels where the joint has them, else
its OFFSET). Up is +Y; lengths are in the file's unit (Bandai: cm).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from app.motion.errors import ShapeError

__all__ = [
    "POSITION_CHANNELS",
    "ROTATION_CHANNELS",
    "CHANNEL_NAMES",
    "Joint",
    "Skeleton",
    "Motion",
]

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNEL_NAMES = POSITION_CHANNELS + ROTATION_CHANNELS


def _vec3(value, what: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ShapeError(f"{what} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{what} must be finite, got {arr.tolist()}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Joint:
    """One joint of a skeleton.

    Parameters
    ----------
    name : str
        Unique joint name.
    parent : int
        Index of the parent joint, -1 for the root.
    offset : (3,) floats
        OFFSET from the parent joint, in the parent's frame (file units).
    channels : tuple of str
        The BVH channels in file order, each one of :data:`CHANNEL_NAMES`, at most once.
    end_site : (3,) floats or None
        OFFSET of the joint's End Site, if it has one.
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...] = ()
    end_site: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ShapeError(f"joint name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "parent", int(self.parent))
        object.__setattr__(self, "offset", _vec3(self.offset, f"offset of joint {self.name!r}"))
        channels = tuple(self.channels)
        for ch in channels:
            if ch not in CHANNEL_NAMES:
                raise ShapeError(f"joint {self.name!r}: unknown channel {ch!r}")
        if len(set(channels)) != len(channels):
            raise ShapeError(f"joint {self.name!r}: repeated channel in {channels}")
        object.__setattr__(self, "channels", channels)
        if self.end_site is not None:
            object.__setattr__(
                self, "end_site", _vec3(self.end_site, f"end site of joint {self.name!r}")
            )

    @property
    def rotation_order(self) -> str:
        """Axes of the rotation channels in file order, e.g. ``"ZXY"`` ("" if none)."""
        return "".join(ch[0] for ch in self.channels if ch in ROTATION_CHANNELS)

    @property
    def position_axes(self) -> tuple[int, ...]:
        """Axis indices (0=X, 1=Y, 2=Z) of the position channels in file order."""
        return tuple("XYZ".index(ch[0]) for ch in self.channels if ch in POSITION_CHANNELS)


@dataclass(frozen=True, repr=False)
class Skeleton:
    """A tree of joints in depth-first order (``parent < index``, root first).

    Parameters
    ----------
    joints : sequence of Joint
        The joints; exactly one has parent -1 and it is the first.
    """

    joints: tuple[Joint, ...]
    _index: dict = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        joints = tuple(self.joints)
        if not joints:
            raise ShapeError("a skeleton needs at least one joint")
        for i, j in enumerate(joints):
            if not isinstance(j, Joint):
                raise ShapeError(f"joints[{i}] is a {type(j).__name__}, not a Joint")
            if i == 0 and j.parent != -1:
                raise ShapeError(f"the first joint {j.name!r} must be the root (parent -1)")
            if i > 0 and not 0 <= j.parent < i:
                raise ShapeError(
                    f"joint {i} ({j.name!r}) has parent {j.parent}; parents must precede "
                    "their children and only the first joint may be a root"
                )
        index = {}
        for i, j in enumerate(joints):
            if j.name in index:
                raise ShapeError(f"duplicate joint name {j.name!r}")
            index[j.name] = i
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "_index", index)

    def __repr__(self) -> str:
        names = ", ".join(self.names[:6]) + (", ..." if self.n_joints > 6 else "")
        return f"Skeleton({self.n_joints} joints: {names})"

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @cached_property
    def parents(self) -> np.ndarray:
        """(J,) int64 parent indices (read-only), -1 for the root."""
        arr = np.array([j.parent for j in self.joints], dtype=np.int64)
        arr.setflags(write=False)
        return arr

    @cached_property
    def offsets(self) -> np.ndarray:
        """(J, 3) float64 OFFSETs (read-only), file units."""
        arr = np.array([j.offset for j in self.joints], dtype=np.float64).reshape(-1, 3)
        arr.setflags(write=False)
        return arr

    @cached_property
    def n_channels(self) -> int:
        """Total number of BVH channels (values per frame)."""
        return sum(len(j.channels) for j in self.joints)

    def index(self, name: str) -> int:
        """Index of the joint called ``name``; raises KeyError naming the joint."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no joint named {name!r} in the skeleton") from None

    def children(self, i: int) -> tuple[int, ...]:
        """Indices of the direct children of joint ``i``."""
        return tuple(k for k, j in enumerate(self.joints) if j.parent == i)

    def signature(self) -> str:
        """A string equal for two skeletons exactly when their motions can be blended.

        It covers joint names, parents and channel layout (names and order), not the
        offsets or end sites. It is a 40-character hex digest.
        """
        desc = ";".join(f"{j.name}|{j.parent}|{','.join(j.channels)}" for j in self.joints)
        return hashlib.sha1(desc.encode("utf-8")).hexdigest()


def _frames_array(value, what: str, n_joints: int) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (n_joints, 3):
        raise ShapeError(
            f"{what} must have shape (n_frames, {n_joints}, 3), got {np.shape(value)}"
        )
    if arr.shape[0] < 1:
        raise ShapeError(f"{what} must have at least one frame, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        f, j, _ = np.argwhere(bad)[0]
        raise ShapeError(f"{what} has a non-finite value at frame {f}, joint {j}")
    return arr


@dataclass(frozen=True, eq=False, repr=False)
class Motion:
    """A motion on a skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    frame_time : float
        Seconds per frame (> 0).
    rotations : (F, J, 3) float64
        Local joint rotations as exponential maps (radians), continuous over time.
    translations : (F, J, 3) float64
        Local joint translations (file units): position channels where the joint has
        them (they replace the OFFSET), else the OFFSET.

    Notes
    -----
    Arrays are converted to contiguous float64 copies owned by the motion. Use
    ``dataclasses.replace(m, rotations=...)`` to derive a new, validated motion.
    """

    skeleton: Skeleton
    frame_time: float
    rotations: np.ndarray
    translations: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.skeleton, Skeleton):
            raise ShapeError(f"skeleton must be a Skeleton, got {type(self.skeleton).__name__}")
        try:
            ft = float(self.frame_time)
        except (TypeError, ValueError):
            raise ShapeError(f"frame_time must be a number, got {self.frame_time!r}") from None
        if not np.isfinite(ft) or ft <= 0:
            raise ShapeError(f"frame_time must be finite and > 0, got {ft}")
        J = self.skeleton.n_joints
        rot = _frames_array(self.rotations, "rotations", J)
        tra = _frames_array(self.translations, "translations", J)
        if rot.shape[0] != tra.shape[0]:
            raise ShapeError(
                f"rotations and translations must have the same number of frames, "
                f"got {rot.shape[0]} and {tra.shape[0]}"
            )
        if rot is self.rotations:
            rot = rot.copy()
        if tra is self.translations:
            tra = tra.copy()
        object.__setattr__(self, "frame_time", ft)
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "translations", tra)

    def __repr__(self) -> str:
        return (f"Motion(n_frames={self.n_frames}, n_joints={self.n_joints}, "
                f"frame_time={self.frame_time:g})")

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def n_joints(self) -> int:
        return self.skeleton.n_joints

    @property
    def fps(self) -> float:
        """Frames per second, ``1 / frame_time``."""
        return 1.0 / self.frame_time

    @property
    def duration(self) -> float:
        """Seconds covered, ``n_frames * frame_time``."""
        return self.n_frames * self.frame_time

    def slice(self, start: int, end: int | None = None) -> Motion:
        """Frames ``start`` to ``end`` (exclusive) as a new motion.

        Negative indices count from the end, like Python slices; the result must hold at
        least one frame.
        """
        F = self.n_frames
        s, e, _ = slice(start, end).indices(F)
        if e <= s:
            raise ShapeError(f"slice({start}, {end}) of a {F}-frame motion is empty")
        return Motion(self.skeleton, self.frame_time, self.rotations[s:e], self.translations[s:e])

    def copy(self) -> Motion:
        return Motion(self.skeleton, self.frame_time, self.rotations, self.translations)
