"""BVH text <-> :class:`~app.motion.skeleton.Motion`.

Reading accepts the standard layout and its common variations: any rotation order,
any subset of the six channels on any joint (3 and 6 channels being the usual ones),
End Sites, tabs, CRLF or CR line ends, irregular whitespace, a UTF-8 byte-order mark and
keywords in any letter case. Position channels *replace* the joint's OFFSET (the local
translation is the channel value; axes without a position channel keep the OFFSET
component). Rotation channels are converted to exponential maps made continuous over time
(:func:`app.motion.rotations.expmap_continuous`).

Anything malformed raises :class:`~app.motion.errors.BVHError` naming the line; nothing
is returned half-built. Numbers are ASCII decimal notation only (``1.5``, ``-2e3``; not
``1_0``, ``0x10`` or non-ASCII digits), every OFFSET and frame value lies within
``bvh_reader.MAX_ABS_VALUE`` (file units or degrees), and the frame time gives a finite frame rate.

Size limits are checked before anything of that size is allocated: the joint count
(``max_joints``) while the hierarchy is read, token by token (a 50,000-deep nesting is
refused after reading 1,000 joints, not after tokenising the whole file), and
frames x joints (``max_frame_joints``) from the ``Frames:`` line, before the frame lines
are read. Parsing needs about 180 bytes per frame x joint (measured with tracemalloc), so
the default of 2,000,000 keeps a parse under about 400 MB; frames x channels is bounded
with it (a joint has at most 6 channels).

Writing (:func:`dumps`) produces the layout Blender's importer and other readers expect:
``HIERARCHY`` / ``ROOT`` / ``JOINT`` / ``End Site`` blocks indented with tabs, then
``MOTION``, ``Frames: N``, ``Frame Time: x`` and one line of values per frame, on the
motion's skeleton and channel order. Rotations are written as Euler angles in degrees in
each joint's channel order.
"""

from __future__ import annotations

import logging
import re

import numpy as np

from app.motion.bvh_reader import (
    _check_size,
    _full_order,
    _motion_from_values,
    _parse_header,
    _parse_hierarchy,
    _parse_values,
    _text_lines,
    _Tokens,
)
from app.motion.errors import BVHError, ShapeError
from app.motion.rotations import expmap_to_matrix, matrix_to_euler
from app.motion.skeleton import Motion, Skeleton

__all__ = [
    "parse",
    "dumps",
    "channel_values",
    "DEFAULT_PRECISION",
    "DEFAULT_MAX_JOINTS",
    "DEFAULT_MAX_FRAME_JOINTS",
]

logger = logging.getLogger(__name__)

DEFAULT_PRECISION = 6
DEFAULT_MAX_JOINTS = 500
DEFAULT_MAX_FRAME_JOINTS = 2_000_000
_NAME_RE = re.compile(r"^[^\s{}]+$")


# --------------------------------------------------------------------------- reading


def parse(
    text: str,
    *,
    max_bytes: int | None = None,
    max_frames: int | None = None,
    max_joints: int | None = DEFAULT_MAX_JOINTS,
    max_frame_joints: int | None = DEFAULT_MAX_FRAME_JOINTS,
    fps_range: tuple[float, float] | None = None,
) -> Motion:
    """Parse BVH text into a :class:`Motion`.

    Parameters
    ----------
    text : str
        The whole file's content.
    max_bytes : int, optional
        Refuse text larger than this many bytes (UTF-8).
    max_frames : int, optional
        Refuse files declaring more frames than this.
    max_joints : int or None
        Refuse hierarchies with more joints than this (None: no limit).
    max_frame_joints : int or None
        Refuse files whose frames x joints exceeds this (None: no limit), before the frame
        lines are read.
    fps_range : (float, float), optional
        Refuse a ``Frame Time`` whose frame rate (1 / frame time) is outside
        ``[low, high]`` frames per second. Without it only a frame rate that is not finite
        (``Frame Time: 1e-320``) is refused.

    Returns
    -------
    Motion
        Rotations (F, J, 3) as continuous exponential maps (radians), translations
        (F, J, 3) local, in the file's length unit.

    Raises
    ------
    BVHError
        For any malformed or unsupported input, with ``.line`` set where it applies.

    Examples
    --------
    >>> m = parse('''HIERARCHY
    ... ROOT Hips
    ... {
    ...   OFFSET 0 0 0
    ...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    ...   End Site
    ...   {
    ...     OFFSET 0 10 0
    ...   }
    ... }
    ... MOTION
    ... Frames: 2
    ... Frame Time: 0.04
    ... 0 90 0 0 0 90
    ... 1 90 0 0 0 -90
    ... ''')
    >>> m.n_frames, m.skeleton.names, round(m.fps, 6)
    (2, ('Hips',), 25.0)
    >>> m.rotations[:, 0].round(4).tolist()
    [[0.0, 1.5708, 0.0], [0.0, -1.5708, 0.0]]
    """
    lines = _text_lines(text, max_bytes)
    tokens = _Tokens(lines)
    skel = _parse_hierarchy(tokens, max_joints)  # reads up to the MOTION line
    motion_at = tokens.motion_at
    if motion_at < 0:
        raise BVHError("missing MOTION section", len(lines))
    n_frames, frame_time, data_start, frames_line = _parse_header(
        lines, motion_at, max_frames, fps_range
    )
    _check_size(skel, n_frames, max_frame_joints, frames_line)
    values = _parse_values(lines, data_start, n_frames, skel.n_channels)
    motion = _motion_from_values(skel, frame_time, values)
    if not (np.isfinite(motion.rotations).all() and np.isfinite(motion.translations).all()):
        raise BVHError("the motion has non-finite rotations or translations")  # defensive
    return motion


# --------------------------------------------------------------------------- writing


def channel_values(motion: Motion) -> np.ndarray:
    """The motion as BVH channel values (F, C) in the skeleton's channel order.

    Positions in file units, rotations as Euler angles in degrees in each joint's
    channel order (first and last angle in (-180, 180], middle in [-90, 90]). A joint
    with fewer than three rotation channels gets the angles of a decomposition whose
    missing axes are 0; exact when its channels can express the rotation (as in any
    parsed file), otherwise the missing part is dropped.
    """
    skel = motion.skeleton
    F = motion.n_frames
    out = np.empty((F, skel.n_channels))
    col = 0
    for j, joint in enumerate(skel.joints):
        rot_axes = joint.rotation_order
        euler = None
        if rot_axes:
            order, slots = _full_order(rot_axes)
            R = expmap_to_matrix(motion.rotations[:, j])
            euler = matrix_to_euler(R, order, degrees=True)[:, slots]
        r = 0
        for ch in joint.channels:
            axis = "XYZ".index(ch[0])
            if ch.endswith("position"):
                out[:, col] = motion.translations[:, j, axis]
            else:
                out[:, col] = euler[:, r]
                r += 1
            col += 1
    return out


def _fmt(x: float) -> str:
    """Shortest positional text that reads back as exactly ``x`` (no exponent)."""
    s = np.format_float_positional(x + 0.0, trim="-")  # + 0.0 turns -0.0 into 0.0
    return "0" if s == "-0" else s


def dumps(motion: Motion, *, precision: int = DEFAULT_PRECISION) -> str:
    """Write a motion as BVH text (``\\n`` line ends, tab indentation).

    Parameters
    ----------
    motion : Motion
    precision : int
        Digits after the decimal point for the frame values (degrees and file units);
        the default 6 keeps a read-write-read round trip within 1e-6. OFFSETs and the
        frame time are written exactly (shortest round-trip form).

    Returns
    -------
    str
        BVH text readable by :func:`parse`, Blender's importer and other readers.
    """
    if not isinstance(motion, Motion):
        raise ShapeError(f"dumps needs a Motion, got {type(motion).__name__}")
    if not isinstance(precision, int) or not 0 <= precision <= 15:
        raise ShapeError(f"precision must be an int in [0, 15], got {precision!r}")
    skel = motion.skeleton
    for joint in skel.joints:
        if not _NAME_RE.match(joint.name):
            raise ShapeError(
                f"joint name {joint.name!r} cannot be written to BVH (it must be one word "
                "without braces)"
            )
    out = _hierarchy_lines(skel)
    values = channel_values(motion)
    values = np.where(np.abs(values) < 0.5 * 10.0 ** (-precision), 0.0, values)  # no "-0.0"
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {_fmt(motion.frame_time)}")
    row = " ".join([f"%.{precision}f"] * values.shape[1])
    out.extend(row % tuple(v) for v in values.tolist())
    return "\n".join(out) + "\n"


def _hierarchy_lines(skel: Skeleton) -> list[str]:
    """The ``HIERARCHY`` section, one line per item, indented with tabs."""
    out: list[str] = ["HIERARCHY"]
    children = [[] for _ in range(skel.n_joints)]
    for i, j in enumerate(skel.joints):
        if j.parent >= 0:
            children[j.parent].append(i)

    def vec(v) -> str:
        return " ".join(_fmt(float(x)) for x in v)

    # iterative depth-first write (the skeleton is in depth-first order already)
    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    while stack:
        i, depth, closing = stack.pop()
        ind = "\t" * depth
        joint = skel.joints[i]
        if closing:
            if joint.end_site is not None:
                out.append(f"{ind}\tEnd Site")
                out.append(f"{ind}\t{{")
                out.append(f"{ind}\t\tOFFSET {vec(joint.end_site)}")
                out.append(f"{ind}\t}}")
            out.append(f"{ind}}}")
            continue
        out.append(f"{ind}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {vec(joint.offset)}")
        # always a CHANNELS line (also "CHANNELS 0"): line-oriented readers such as
        # Blender's expect it right after OFFSET
        out.append(f"{ind}\tCHANNELS {' '.join([str(len(joint.channels)), *joint.channels])}")
        stack.append((i, depth, True))
        for c in reversed(children[i]):
            stack.append((c, depth + 1, False))
    return out
