"""The BVH reader's grammar: tokens, the hierarchy, the motion header and the frame values.

`app.motion.bvh.parse` is the entry point (its notes say what is accepted and refused);
the pieces here read one section each, check it and name the line of any problem
(:class:`~app.motion.errors.BVHError`). Numbers are ASCII decimal notation only, and every
OFFSET and frame value lies within ``MAX_ABS_VALUE`` (file units or degrees).
"""

from __future__ import annotations

import re

import numpy as np

from app.motion.errors import BVHError, ShapeError
from app.motion.rotations import euler_to_quat, expmap_continuous, quat_to_expmap
from app.motion.skeleton import CHANNEL_NAMES, Joint, Motion, Skeleton

__all__ = ["MAX_ABS_VALUE"]

MAX_ABS_VALUE = 1e6  # largest |OFFSET|, |position| (file units) and |angle| (degrees)
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
_FRAMES_RE = re.compile(r"^frames\s*:\s*(\S*)\s*$", re.IGNORECASE | re.ASCII)
_FRAME_TIME_RE = re.compile(r"^frame\s*time\s*:\s*(\S*)\s*$", re.IGNORECASE | re.ASCII)
_MAX_DEPTH = 1000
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


def _text_lines(text: str, max_bytes: int | None) -> list[str]:
    """The text's lines without a trailing blank run, after the checks of the whole text.

    Refuses a non-str, text over ``max_bytes`` (UTF-8), empty text and NUL characters;
    drops a byte-order mark. Only CR, LF and CRLF end lines (``str.splitlines`` would also
    split on \\v, \\f, ...).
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
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def _parse_hierarchy(tokens: _Tokens, max_joints: int | None) -> Skeleton:
    """Read ``HIERARCHY`` up to the ``MOTION`` line into a skeleton (joints depth-first)."""
    tokens.keyword("HIERARCHY")
    _, root_line = tokens.keyword("ROOT")
    joints: list[dict] = []
    names: dict[str, int] = {}
    stack = [_open_joint(tokens, joints, names, -1, root_line, max_joints)]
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
            stack.append(_open_joint(tokens, joints, names, stack[-1], line, max_joints))
        elif up == "END":
            _read_end_site(tokens, joints[stack[-1]], line)
        elif up in ("OFFSET", "CHANNELS"):
            raise BVHError(
                f"unexpected {tok} in joint {joints[stack[-1]]['name']!r} "
                "(OFFSET and CHANNELS come first, once)", line
            )
        elif up == "ROOT":
            raise BVHError("a second ROOT inside a joint (unbalanced braces?)", line)
        else:
            raise BVHError(f"expected JOINT, End Site or '}}', found {tok!r}", line)
    _check_hierarchy_end(tokens)
    return _skeleton_of(joints, root_line)


def _open_joint(
    tokens: _Tokens,
    joints: list[dict],
    names: dict[str, int],
    parent: int,
    line: int,
    max_joints: int | None,
) -> int:
    """Read a joint's name, ``{``, OFFSET and CHANNELS into ``joints``; return its index."""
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
        channels = _read_channels(tokens, name)
    # a joint without CHANNELS is static (tolerated: some exporters omit the line)
    names[name] = len(joints)
    joints.append(
        {"name": name, "parent": parent, "offset": offset, "channels": channels,
         "end_site": None, "line": line}
    )
    return len(joints) - 1


def _read_channels(tokens: _Tokens, name: str) -> tuple[str, ...]:
    """The channel count and names after ``CHANNELS`` (0 to 6 distinct, canonical case)."""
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
    return tuple(chans)


def _read_end_site(tokens: _Tokens, owner: dict, line: int) -> None:
    """Read an ``End Site`` block (after ``END``) into ``owner["end_site"]``."""
    _, site_line = tokens.keyword("SITE")
    nxt, nxt_line = tokens.peek()
    if nxt is not None and nxt != "{" and nxt_line == site_line:
        tokens.next("an End Site name")  # some exporters name End Sites; ignored
    if owner["end_site"] is not None:
        raise BVHError(f"joint {owner['name']!r} has a second End Site", line)
    tokens.keyword("{")
    tokens.keyword("OFFSET")
    owner["end_site"] = tuple(
        tokens.number(f"the End Site OFFSET of {owner['name']!r}") for _ in range(3)
    )
    tokens.keyword("}")


def _check_hierarchy_end(tokens: _Tokens) -> None:
    """Refuse anything but ``MOTION`` (or the end) after the root joint is closed."""
    extra, line = tokens.peek()
    if extra is not None:
        if _ascii_upper(extra) == "ROOT":
            raise BVHError("more than one ROOT is not supported", line)
        if extra == "}":
            raise BVHError("unbalanced braces: '}' after the root joint was closed", line)
        raise BVHError(f"expected MOTION after the hierarchy, found {extra!r}", line)


def _skeleton_of(joints: list[dict], root_line: int) -> Skeleton:
    """The skeleton of the joints read; refuses a hierarchy without any channel."""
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
