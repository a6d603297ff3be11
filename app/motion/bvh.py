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
``MAX_ABS_VALUE`` (file units or degrees), and the frame time gives a finite frame rate.

Size limits are checked before anything of that size is allocated: the joint count
(``max_joints``) while the hierarchy is read, token by token (a 50,000-deep nesting is
refused after reading ``_MAX_DEPTH`` joints, not after tokenising the whole file), and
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

from app.motion.errors import BVHError, ShapeError
from app.motion.rotations import (
    euler_to_quat,
    expmap_continuous,
    expmap_to_matrix,
    matrix_to_euler,
    quat_to_expmap,
)
from app.motion.skeleton import CHANNEL_NAMES, Joint, Motion, Skeleton

__all__ = [
    "parse",
    "dumps",
    "channel_values",
    "DEFAULT_PRECISION",
    "DEFAULT_MAX_JOINTS",
    "DEFAULT_MAX_FRAME_JOINTS",
    "MAX_ABS_VALUE",
]

logger = logging.getLogger(__name__)

DEFAULT_PRECISION = 6
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
DEFAULT_MAX_JOINTS = 500
DEFAULT_MAX_FRAME_JOINTS = 2_000_000
MAX_ABS_VALUE = 1e6  # largest |OFFSET|, |position| (file units) and |angle| (degrees)
_FRAMES_RE = re.compile(r"^frames\s*:\s*(\S*)\s*$", re.IGNORECASE | re.ASCII)
_FRAME_TIME_RE = re.compile(r"^frame\s*time\s*:\s*(\S*)\s*$", re.IGNORECASE | re.ASCII)
_MAX_DEPTH = 1000
_NAME_RE = re.compile(r"^[^\s{}]+$")
_NUMBER_RE = re.compile(  # ASCII decimal notation only (Python's float() takes more)
    r"^[+-]?(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|nan|inf|infinity)$",
    re.IGNORECASE | re.ASCII,  # re.ASCII: no dotless i matching "inf", no Kelvin sign
)
_COUNT_RE = re.compile(r"^[0-9]{1,15}$")  # ASCII digits only (int() takes any script)


def _ascii_upper(tok: str) -> str:
    """``tok`` upper-cased if it is ASCII (so "jo\u0131nt" is not the keyword JOINT)."""
    return tok.upper() if tok.isascii() else tok


# --------------------------------------------------------------------------- reading


class _Tokens:
    """Whitespace-separated tokens of the hierarchy with their 1-based line numbers.

    The hierarchy ends before the first line whose first token is ``MOTION`` (then
    ``motion_at`` is its 0-based index; -1 when there is none). Lines are split as the
    parser reaches them, so an error (too deep, too many joints) is raised without reading
    the rest of the file.
    """

    def __init__(self, lines: list[str]) -> None:
        self._lines = lines
        self._line = 0  # next line to split
        self._buf: list[str] = []  # tokens of the current line, reversed
        self._buf_line = 0
        self._done = False
        self.motion_at = -1

    @property
    def end_line(self) -> int:
        """Last line of the hierarchy (1-based), once the tokens have run out."""
        return max(self._line if self.motion_at < 0 else self.motion_at, 1)

    def _fill(self) -> bool:
        while not self._buf:
            if self._done or self._line >= len(self._lines):
                self._done = True
                return False
            toks = self._lines[self._line].split()
            if toks and _ascii_upper(toks[0]) == "MOTION":
                self.motion_at = self._line
                self._done = True
                return False
            self._buf = toks[::-1]
            self._line += 1
            self._buf_line = self._line
        return True

    def peek(self) -> tuple[str | None, int]:
        if self._fill():
            return self._buf[-1], self._buf_line
        return None, self.end_line

    def next(self, what: str) -> tuple[str, int]:
        if not self._fill():
            raise BVHError(f"expected {what}, found the end of the hierarchy", self.end_line)
        return self._buf.pop(), self._buf_line

    def keyword(self, *expected: str) -> tuple[str, int]:
        tok, line = self.next(" or ".join(expected))
        if _ascii_upper(tok) not in expected:
            raise BVHError(f"expected {' or '.join(expected)}, found {tok!r}", line)
        return _ascii_upper(tok), line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        if not _NUMBER_RE.match(tok):
            raise BVHError(f"expected a number for {what}, found {tok!r}", line)
        value = float(tok)
        if not np.isfinite(value):
            raise BVHError(f"{what} must be finite, found {tok!r}", line)
        if abs(value) > MAX_ABS_VALUE:
            raise BVHError(f"{what} is {tok}, beyond the limit of +-{MAX_ABS_VALUE:g}", line)
        return value


def _parse_hierarchy(tokens: _Tokens, max_joints: int | None) -> Skeleton:
    tokens.keyword("HIERARCHY")
    _, root_line = tokens.keyword("ROOT")
    joints: list[dict] = []
    names: dict[str, int] = {}

    def open_joint(parent: int, line: int) -> int:
        name, nline = tokens.next("a joint name")
        if name == "{" or name == "}":
            raise BVHError(f"expected a joint name, found {name!r}", nline)
        if name in names:
            raise BVHError(f"duplicate joint name {name!r}", nline)
        if max_joints is not None and len(joints) >= max_joints:
            raise BVHError(f"more than {max_joints} joints (the limit)", nline)
        tokens.keyword("{")
        tokens.keyword("OFFSET")
        offset = tuple(tokens.number(f"the OFFSET of {name!r}") for _ in range(3))
        channels: tuple[str, ...] = ()
        tok, _ = tokens.peek()
        if tok is not None and _ascii_upper(tok) == "CHANNELS":
            tokens.next("CHANNELS")
            count_tok, cline = tokens.next("a channel count")
            if not _COUNT_RE.match(count_tok):
                raise BVHError(
                    f"expected a channel count for {name!r}, found {count_tok!r}", cline
                )
            count = int(count_tok)
            if not 0 <= count <= 6:
                raise BVHError(f"joint {name!r} declares {count} channels (0 to 6 allowed)",
                               cline)
            chans = []
            for _ in range(count):
                ch, chline = tokens.next(f"a channel name for {name!r}")
                canon = _CHANNEL_LOOKUP.get(ch.lower())
                if canon is None:
                    raise BVHError(f"unknown channel {ch!r} on joint {name!r}", chline)
                if canon in chans:
                    raise BVHError(f"channel {canon} repeated on joint {name!r}", chline)
                chans.append(canon)
            channels = tuple(chans)
        # a joint without CHANNELS is static (tolerated: some exporters omit the line)
        names[name] = len(joints)
        joints.append(
            {"name": name, "parent": parent, "offset": offset, "channels": channels,
             "end_site": None, "line": line}
        )
        return len(joints) - 1

    stack = [open_joint(-1, root_line)]
    while stack:
        if tokens.peek()[0] is None:
            raise BVHError(
                f"joint {joints[stack[-1]]['name']!r} (line {joints[stack[-1]]['line']}) is not "
                f"closed before the end of the hierarchy: unbalanced braces", tokens.end_line
            )
        tok, line = tokens.next("JOINT, End Site or '}'")
        up = _ascii_upper(tok)
        if up == "}":
            stack.pop()
        elif up == "JOINT":
            if len(stack) >= _MAX_DEPTH:
                raise BVHError(f"hierarchy nested deeper than {_MAX_DEPTH} joints", line)
            stack.append(open_joint(stack[-1], line))
        elif up == "END":
            _, site_line = tokens.keyword("SITE")
            nxt, nxt_line = tokens.peek()
            if nxt is not None and nxt != "{" and nxt_line == site_line:
                tokens.next("an End Site name")  # some exporters name End Sites; ignored
            owner = joints[stack[-1]]
            if owner["end_site"] is not None:
                raise BVHError(f"joint {owner['name']!r} has a second End Site", line)
            tokens.keyword("{")
            tokens.keyword("OFFSET")
            owner["end_site"] = tuple(
                tokens.number(f"the End Site OFFSET of {owner['name']!r}") for _ in range(3)
            )
            tokens.keyword("}")
        elif up in ("OFFSET", "CHANNELS"):
            raise BVHError(
                f"unexpected {tok} in joint {joints[stack[-1]]['name']!r} "
                "(OFFSET and CHANNELS come first, once)", line
            )
        elif up == "ROOT":
            raise BVHError("a second ROOT inside a joint (unbalanced braces?)", line)
        else:
            raise BVHError(f"expected JOINT, End Site or '}}', found {tok!r}", line)
    extra, line = tokens.peek()
    if extra is not None:
        if _ascii_upper(extra) == "ROOT":
            raise BVHError("more than one ROOT is not supported", line)
        if extra == "}":
            raise BVHError("unbalanced braces: '}' after the root joint was closed", line)
        raise BVHError(f"expected MOTION after the hierarchy, found {extra!r}", line)
    try:
        skel = Skeleton(tuple(
            Joint(j["name"], j["parent"], j["offset"], j["channels"], j["end_site"])
            for j in joints
        ))
    except ShapeError as exc:  # defensive: the grammar should have caught it
        raise BVHError(str(exc)) from None
    if skel.n_channels == 0:
        raise BVHError("the hierarchy declares no channels", root_line)
    return skel


def _next_nonblank(lines: list[str], n: int) -> int:
    while n < len(lines) and not lines[n].strip():
        n += 1
    return n


def _parse_header(
    lines: list[str],
    motion_at: int,
    max_frames: int | None,
    fps_range: tuple[float, float] | None,
):
    first = lines[motion_at].split()
    if len(first) > 1:
        raise BVHError(f"unexpected text after MOTION: {' '.join(first[1:])!r}", motion_at + 1)
    n = _next_nonblank(lines, motion_at + 1)
    if n >= len(lines):
        raise BVHError("missing 'Frames:' after MOTION", len(lines))
    m = _FRAMES_RE.match(lines[n].strip())
    if not m:
        raise BVHError(f"expected 'Frames: N', found {lines[n].strip()[:40]!r}", n + 1)
    if not _COUNT_RE.match(m.group(1)):
        raise BVHError(f"'Frames:' needs an integer, found {m.group(1)[:40]!r}", n + 1)
    n_frames = int(m.group(1))
    frames_line = n + 1
    if n_frames <= 0:
        raise BVHError(f"the file has {n_frames} frames; at least one is needed", n + 1)
    if max_frames is not None and n_frames > max_frames:
        raise BVHError(f"{n_frames} frames is more than the limit of {max_frames}", n + 1)
    n = _next_nonblank(lines, n + 1)
    if n >= len(lines):
        raise BVHError("missing 'Frame Time:' after 'Frames:'", len(lines))
    m = _FRAME_TIME_RE.match(lines[n].strip())
    if not m:
        raise BVHError(f"expected 'Frame Time: x', found {lines[n].strip()[:40]!r}", n + 1)
    if not _NUMBER_RE.match(m.group(1)):
        raise BVHError(f"'Frame Time:' needs a number, found {m.group(1)[:40]!r}", n + 1)
    frame_time = float(m.group(1))
    if not np.isfinite(frame_time) or frame_time <= 0 or not np.isfinite(1.0 / frame_time):
        raise BVHError(
            f"'Frame Time:' must be finite and > 0 with a finite frame rate, found "
            f"{m.group(1)!r}", n + 1
        )
    if fps_range is not None:
        lo, hi = fps_range
        if not lo <= 1.0 / frame_time <= hi:
            raise BVHError(
                f"'Frame Time: {m.group(1)}' is {1.0 / frame_time:.6g} frames per second, "
                f"outside the accepted {lo:g} to {hi:g}", n + 1
            )
    return n_frames, frame_time, n + 1, frames_line


def _check_size(skel: Skeleton, n_frames: int, max_frame_joints: int | None, line: int) -> None:
    """Refuse frames x joints above the limit before the arrays of that size exist."""
    if max_frame_joints is not None and n_frames * skel.n_joints > max_frame_joints:
        raise BVHError(
            f"{n_frames} frames x {skel.n_joints} joints is {n_frames * skel.n_joints} "
            f"frame-joints, more than the limit of {max_frame_joints}", line
        )


def _parse_values(lines: list[str], start: int, n_frames: int, n_channels: int) -> np.ndarray:
    rows = [(n, line) for n, line in enumerate(lines[start:], start) if line.strip()]
    if len(rows) < n_frames:
        raise BVHError(
            f"truncated motion: 'Frames:' says {n_frames} but the file ends after "
            f"{len(rows)} frame lines", rows[-1][0] + 1 if rows else start
        )
    if len(rows) > n_frames:
        raise BVHError(
            f"more frame lines than 'Frames: {n_frames}' (unexpected data after the last "
            "frame)", rows[n_frames][0] + 1
        )
    values = None
    try:  # fast path: numpy's C reader
        values = np.loadtxt([line for _, line in rows], dtype=np.float64, comments=None,
                            ndmin=2)
    except ValueError:
        pass
    if values is None or values.shape != (n_frames, n_channels):
        values = _parse_values_slowly(rows, n_channels)
    finite = np.isfinite(values)
    if not finite.all():
        k, c = np.argwhere(~finite)[0]
        raise BVHError(
            f"non-finite value {rows[k][1].split()[c]!r} in frame {k + 1}, channel {c + 1}",
            rows[k][0] + 1,
        )
    big = np.abs(values) > MAX_ABS_VALUE
    if big.any():
        k, c = np.argwhere(big)[0]
        raise BVHError(
            f"value {rows[k][1].split()[c]!r} in frame {k + 1}, channel {c + 1} is beyond "
            f"the limit of +-{MAX_ABS_VALUE:g} (file units or degrees)", rows[k][0] + 1,
        )
    return values


def _parse_values_slowly(rows: list[tuple[int, str]], n_channels: int) -> np.ndarray:
    """Line by line, to name the line of a problem (or read what numpy refused); holds one
    line's tokens at a time."""
    # frame-count errors first, whatever the values: cheap and the likelier mistake
    for k, (n, line) in enumerate(rows):
        count = len(line.split())
        if count != n_channels:
            raise BVHError(
                f"frame {k + 1} has {count} values, expected {n_channels} (one per channel)",
                n + 1,
            )
    values = np.empty((len(rows), n_channels))
    for k, (n, line) in enumerate(rows):
        vals = line.split()
        for v in vals:
            if not _NUMBER_RE.match(v):
                raise BVHError(f"non-numeric value {v[:40]!r} in the motion data", n + 1)
        values[k] = [float(v) for v in vals]
    return values


def _motion_from_values(skel: Skeleton, frame_time: float, values: np.ndarray) -> Motion:
    F, J = values.shape[0], skel.n_joints
    trans = np.broadcast_to(skel.offsets, (F, J, 3)).copy()
    quats = np.zeros((F, J, 4))
    quats[..., 0] = 1.0
    col = 0
    for j, joint in enumerate(skel.joints):
        rot_cols, rot_axes = [], ""
        for ch in joint.channels:
            axis = "XYZ".index(ch[0])
            if ch.endswith("position"):
                trans[:, j, axis] = values[:, col]
            else:
                rot_cols.append(col)
                rot_axes += ch[0]
            col += 1
        if rot_cols:
            order, slots = _full_order(rot_axes)
            angles = np.zeros((F, 3))
            angles[:, slots] = values[:, rot_cols]
            quats[:, j] = euler_to_quat(angles, order, degrees=True)
    rot = expmap_continuous(quat_to_expmap(quats))
    return Motion(skel, frame_time, rot, trans)


def _full_order(axes: str) -> tuple[str, list[int]]:
    """A 3-axis Euler order for 1-3 rotation channels, and where their angles go in it.

    Missing axes get angle 0 and are placed so the decomposition of a representable
    rotation gives them back as 0: one channel goes first (``X`` -> ``XYZ``, slots [0]);
    two channels go first and last around the missing axis (``ZX`` -> ``ZYX``, slots
    [0, 2]), where a middle angle of 0 is the unique solution.
    """
    missing = "".join(a for a in "XYZ" if a not in axes)
    if len(axes) == 3:
        return axes, [0, 1, 2]
    if len(axes) == 2:
        return axes[0] + missing + axes[1], [0, 2]
    return axes + missing, [0]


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
    if not isinstance(text, str):
        raise BVHError(f"BVH text must be a str, got {type(text).__name__}")
    if max_bytes is not None:
        size = len(text) if text.isascii() else len(text.encode("utf-8", "surrogatepass"))
        if size > max_bytes:
            raise BVHError(f"the BVH text is {size} bytes, more than the limit of {max_bytes}")
    if text.startswith("\ufeff"):
        text = text[1:]
    if not text.strip():
        raise BVHError("empty BVH text")
    if "\x00" in text:
        raise BVHError("the BVH text contains NUL characters (binary data?)",
                       text.count("\n", 0, text.index("\x00")) + 1)
    # only CR, LF and CRLF end lines (str.splitlines would also split on \v, \f, ...)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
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
    values = channel_values(motion)
    values = np.where(np.abs(values) < 0.5 * 10.0 ** (-precision), 0.0, values)  # no "-0.0"
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {_fmt(motion.frame_time)}")
    row = " ".join([f"%.{precision}f"] * values.shape[1])
    out.extend(row % tuple(v) for v in values.tolist())
    return "\n".join(out) + "\n"
