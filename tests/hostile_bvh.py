"""A hostile-BVH test set, generated (no copied data), shared by the parser and API tests.

``structural_cases()``: hand-written attacks (memory bombs through many static joints,
deep nesting, huge counts, bad numbers in every numeric slot, non-finite and out-of-range
values, truncation, unicode digits and separators, long lines). Every one of them must be
refused.

``mutation_cases(n, seed)``: ``n`` random mutations of a small valid file (tokens
replaced by hostile tokens, deleted or repeated, lines dropped or swapped, truncation,
inserted characters), deterministic for a seed. Each either parses or is refused.

Limits used with them are the service defaults (``PARSE_LIMITS``).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

PARSE_LIMITS = {
    "max_frames": 100_000,
    "max_joints": 500,
    "max_frame_joints": 2_000_000,
    "fps_range": (1.0, 1000.0),
}

VALID = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 3 -2 0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -8 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
1 90 2 0 0 0 10 20 30 -5 5 0
2 91 3 10 0 0 11 21 31 -6 6 1
3 92 4 20 0 0 12 22 32 -7 7 2
"""

HOSTILE_TOKENS = [
    "", "{", "}", "{}", "JOINT", "ROOT", "End", "Site", "OFFSET", "CHANNELS", "MOTION",
    "Frames:", "nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e308", "-1e308",
    "1e309", "1e999", "1e-320", "1e-400", "9" * 400, "1" * 5000, "1e6", "1000001", "-1e7",
    "0", "-0", "+.5", "5.", ".", "-", "+", "e5", "1e", "1e+", "--1", "1.2.3", "1,5",
    "0x10", "0x1p-4", "0b1", "1_0", "1_000.5", "1d5", "1.5j",
    "\u0661", "\u0663", "\u0661\u0660", "\uff11", "\uff13", "\u0967", "\u00b2", "\u2155",
    "\u0131nf", "\u0130nf", "n\u0430n", "\u212a", "jo\u0131nt", "JO\u0130NT",
    "\u0280\u1d0f\u1d0f\u1d1b",
    "\u00a0", "\u2028", "\u2029", "\u200b", "\u200f", "\ufeff", "\x0b", "\x0c", "\x1c", "\x85",
    "\x00", "\ud800", "\U0001f600", "e\u0301", "Xrotation", "Wrotation", "xPOSITION",
    "99", "7", "-1", "1" * 20, "#", "//", "\\", "'", '"',
]

INSERT_CHARS = "{} \t\n\r0123456789.-+eE" + "".join(
    t for t in HOSTILE_TOKENS if len(t) == 1
)


@dataclass(frozen=True)
class Case:
    name: str
    text: str
    must_fail: bool  # True: the parser must refuse it


def _hierarchy_siblings(n_joints: int, root_channels: str = "CHANNELS 1 Xrotation") -> str:
    """A ROOT with one channel and ``n_joints`` static sibling joints (no channels)."""
    parts = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", root_channels]
    parts += [f"JOINT a{i} {{ OFFSET 0 0 0 }}" for i in range(n_joints)]
    parts.append("}")
    return "\n".join(parts) + "\n"


def sibling_bomb(n_joints: int, n_frames: int) -> str:
    """The memory bomb: tiny text, (n_frames, n_joints + 1, 3) arrays if accepted."""
    return _hierarchy_siblings(n_joints) + (
        f"MOTION\nFrames: {n_frames}\nFrame Time: 0.0333333\n" + "0\n" * n_frames
    )


def deep_nesting(depth: int, *, closed: bool = True, channels: bool = True) -> str:
    rot3 = "CHANNELS 3 Zrotation Xrotation Yrotation"
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", rot3]
    for i in range(1, depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0"]
        if channels:
            lines.append(rot3)
    if closed:
        lines += ["}"] * depth
    n_channels = 3 * depth if channels else 3
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.04", " ".join(["0"] * n_channels)]
    return "\n".join(lines) + "\n"


def _with_header(frames: str = "3", frame_time: str = "0.0333333") -> str:
    return VALID.replace("Frames: 3", f"Frames: {frames}").replace(
        "Frame Time: 0.0333333", f"Frame Time: {frame_time}"
    )


def _with_value(row: int, col: int, token: str) -> str:
    lines = VALID.split("\n")
    at = lines.index("Frame Time: 0.0333333") + 1 + row
    vals = lines[at].split(" ")
    vals[col] = token
    lines[at] = " ".join(vals)
    return "\n".join(lines)


def structural_cases() -> list[Case]:
    """Attacks that must all be refused."""
    cases: list[Case] = []

    def add(name: str, text: str) -> None:
        cases.append(Case(name, text, True))

    # memory bombs: many static joints, frames x joints above the limit
    for joints, frames in [(30_000, 10_000), (10_000, 10_000), (2_000, 1_000), (501, 1),
                           (499, 4_100), (499, 10_000), (200, 10_000), (100, 20_001),
                           (20, 95_300), (1, 100_001)]:
        add(f"sibling bomb {joints} joints x {frames} frames", sibling_bomb(joints, frames))
    add("declared bomb, data missing", _hierarchy_siblings(499) + "MOTION\nFrames: 99999\n"
        "Frame Time: 0.03\n0\n")
    add("huge frame count, one line", _with_header("99999999999"))
    # deep nesting (closed and unclosed)
    for depth in (1_001, 5_000, 50_000):
        add(f"nesting {depth} deep", deep_nesting(depth))
        add(f"nesting {depth} deep, unclosed", deep_nesting(depth, closed=False))
        add(f"nesting {depth} deep, static", deep_nesting(depth, channels=False))
    add("nesting 600 deep (joint limit)", deep_nesting(600))
    add("braces only", "HIERARCHY\nROOT r\n" + "{\n" * 50_000)
    # counts
    for tok in ("0", "-1", "1e3", "3.0", "\u0663", "\uff13", "1_0", "", "x", "9" * 30,
                "9" * 5000, "0x3", "+3 junk"):
        add(f"Frames: {tok[:20]!r}", _with_header(frames=tok))
    for tok in ("7", "99", "-1", "\u0663", "\uff13", "3.0", "1_0", "9" * 30, "9" * 5000):
        add(f"CHANNELS {tok[:20]!r}",
            VALID.replace("CHANNELS 3 Zrotation", f"CHANNELS {tok} Zrotation", 1))
    # frame time
    for tok in ("1e-320", "5e-324", "1e308", "1e-308", "0", "-0.033", "nan", "inf", "-inf",
                "\u0661", "\u0660.\u0660\u0663", "1_0", "0x1p-4", "", "abc", "0.0333.3",
                "2", "0.0001", "1e-4", "\u0131nf", "\uff10.\uff10\uff13"):
        add(f"Frame Time: {tok!r}", _with_header(frame_time=tok))
    # values: non-finite, beyond the magnitude, unicode digits, bad syntax
    for tok in ("1e308", "-1e308", "1e309", "1e999", "1" * 400, "1000000.5", "-2e6", "nan",
                "NaN", "inf", "-Infinity", "\u0131nf", "\u0130NF", "\u0661", "\uff11",
                "\u0967", "1_0", "0x10", "1,5", "1.2.3", "--1", "e5", ".", "1e", "\u00b2"):
        add(f"root position {tok[:20]!r}", _with_value(0, 0, tok))
        add(f"rotation {tok[:20]!r}", _with_value(2, 7, tok))
    for tok in ("1e308", "1e7", "nan", "inf", "\u0661", "1_0", "\u0131nf", "0x10"):
        add(f"OFFSET {tok!r}", VALID.replace("OFFSET 3 -2 0", f"OFFSET 3 {tok} 0", 1))
        add(f"End Site OFFSET {tok!r}", VALID.replace("OFFSET 0 -8 0", f"OFFSET 0 {tok} 0", 1))
    # truncation at the structure's seams
    for marker in ("MOTION", "Frames:", "Frame Time:", "End Site", "CHANNELS 3", "}\nMOTION"):
        add(f"truncated before {marker!r}", VALID[: VALID.index(marker)])
    add("truncated mid-frame", VALID[:-10])
    add("frame lines missing", VALID.rsplit("\n", 3)[0] + "\n")
    add("one frame line too many", VALID + "4 93 5 0 0 0 13 23 33 -8 8 3\n")
    # unicode separators and look-alike keywords
    for sep in ("\u2028", "\u2029", "\x85", "\x0b", "\x0c", "\x1c"):
        add(f"separator {sep!r} instead of a line end",
            VALID.replace("\nMOTION", sep + "MOTION"))
    add("nbsp inside a number", _with_value(1, 3, "1\u00a00"))
    add("dotless-i JOINT", VALID.replace("JOINT Leg", "JO\u0131NT Leg"))
    add("dotted-I ROOT", VALID.replace("ROOT Hips", "R\u0130OT Hips"))
    add("lone surrogate", _with_value(0, 1, "\ud800"))
    add("NUL byte", VALID.replace("MOTION", "MOT\x00ION"))
    add("empty", "")
    add("whitespace", " \n\t\r\n" * 1000)
    add("one huge token", "HIERARCHY\nROOT " + "a" * 2_000_000 + "\n")
    add("one huge line of numbers", VALID.rsplit("\n", 2)[0] + "\n" + "1 " * 500_000 + "\n")
    add("two roots", VALID.replace("MOTION", "ROOT Extra\n{\nOFFSET 0 0 0\n}\nMOTION", 1))
    add("second End Site", VALID.replace("End Site", "End Site\n{\nOFFSET 0 0 0\n}\nEnd Site", 1))
    add("no channels at all", VALID.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation "
                                            "Xrotation Yrotation", "CHANNELS 0")
        .replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0")
        .replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 0"))
    return cases


def _mutate(text: str, rng: random.Random) -> str:
    op = rng.randrange(9)
    if op == 0:  # replace a token with a hostile one
        toks = text.split(" ")
        toks[rng.randrange(len(toks))] = rng.choice(HOSTILE_TOKENS)
        return " ".join(toks)
    if op == 1:  # replace a whitespace-separated token anywhere (also keywords)
        lines = text.split("\n")
        k = rng.randrange(len(lines))
        words = lines[k].split()
        if words:
            words[rng.randrange(len(words))] = rng.choice(HOSTILE_TOKENS)
            lines[k] = " ".join(words)
        return "\n".join(lines)
    if op == 2:  # delete a token
        toks = text.split(" ")
        del toks[rng.randrange(len(toks))]
        return " ".join(toks)
    if op == 3:  # repeat a line many times
        lines = text.split("\n")
        k = rng.randrange(len(lines))
        lines[k:k] = [lines[k]] * rng.choice((2, 10, 1000))
        return "\n".join(lines)
    if op == 4:  # drop a line
        lines = text.split("\n")
        del lines[rng.randrange(len(lines))]
        return "\n".join(lines)
    if op == 5:  # swap two lines
        lines = text.split("\n")
        a, b = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[a], lines[b] = lines[b], lines[a]
        return "\n".join(lines)
    if op == 6:  # truncate
        return text[: rng.randrange(len(text) + 1)]
    if op == 7:  # insert characters
        at = rng.randrange(len(text) + 1)
        chars = "".join(rng.choice(INSERT_CHARS) for _ in range(rng.randint(1, 4)))
        return text[:at] + chars + text[at:]
    at = rng.randrange(len(text))  # replace one character
    return text[:at] + rng.choice(INSERT_CHARS) + text[at + 1:]


def mutation_cases(n: int, seed: int = 0) -> list[Case]:
    """``n`` mutations (1 to 3 edits each) of :data:`VALID` and of a small sibling file."""
    rng = random.Random(seed)
    bases = (VALID, sibling_bomb(4, 3))
    out = []
    for i in range(n):
        text = bases[i % 7 == 6]
        for _ in range(rng.choice((1, 1, 2, 3))):
            text = _mutate(text, rng)
        out.append(Case(f"mutation {i}", text, False))
    return out
