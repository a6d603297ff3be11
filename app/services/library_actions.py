"""Where a library file's action comes from: a regex on its path below the imported
directory (a named group ``action``, optionally ``performer``), or a CSV ``file,action``.
Both are checked up front, before any file is read (:meth:`ActionRule.build`)."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from app.errors import InvalidInput

__all__ = ["MAX_ACTION_CHARS", "ActionRule", "compile_action_regex", "read_actions_csv"]

MAX_ACTION_CHARS = 128  # Fragment.action


@dataclass(frozen=True)
class ActionRule:
    """Where a file's action comes from: a regex on its relative path, a CSV mapping of
    relative path to action, or nothing (no file gets an action)."""

    pattern: re.Pattern[str] | None = None
    table: Mapping[str, str] | None = None

    @classmethod
    def build(
        cls, *, action_regex: str | None = None, actions_csv: Path | None = None
    ) -> ActionRule:
        """Checked up front: :class:`InvalidInput` for both given, a regex that does not
        compile or has no group ``action``, or a CSV that cannot be read."""
        if action_regex is not None and actions_csv is not None:
            raise InvalidInput("give an action regex or an actions CSV, not both")
        if action_regex is not None:
            return cls(pattern=compile_action_regex(action_regex))
        if actions_csv is not None:
            return cls(table=read_actions_csv(actions_csv))
        return cls()

    def of(self, rel_path: str) -> tuple[str | None, str]:
        """``(action or None, performer)`` of the file ``rel_path``."""
        if self.pattern is not None:
            m = self.pattern.search(rel_path)
            if m is None:
                return None, ""
            groups = m.groupdict()
            return _action(groups.get("action")), (groups.get("performer") or "").strip()
        if self.table is not None:
            return _action(self.table.get(rel_path)), ""
        return None, ""


def _action(value: str | None) -> str | None:
    value = (value or "").strip()
    return value[:MAX_ACTION_CHARS] or None


def compile_action_regex(action_regex: str) -> re.Pattern[str]:
    """The compiled regex; :class:`InvalidInput` when it does not compile or lacks the
    named group ``action``."""
    try:
        pattern = re.compile(action_regex)
    except re.error as exc:
        raise InvalidInput(
            f"the action regex {action_regex!r} is not a regular expression: {exc}",
            code="bad_action_regex",
        ) from None
    if "action" not in pattern.groupindex:
        raise InvalidInput(
            f"the action regex {action_regex!r} has no named group 'action'; write it as "
            "e.g. 'dataset-1_(?P<action>[a-z-]+)_'",
            code="bad_action_regex",
        )
    return pattern


def _normal_rel(path: str) -> str:
    return PurePosixPath(path.strip().replace("\\", "/")).as_posix().removeprefix("./")


def read_actions_csv(path: Path) -> dict[str, str]:
    """``{relative path: action}`` from a CSV ``file,action`` (a header row ``file,action``
    is optional); :class:`InvalidInput` naming the line of a bad row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"cannot read the actions CSV {path}: {exc}") from None
    table: dict[str, str] = {}
    try:
        for n, row in enumerate(csv.reader(io.StringIO(text)), 1):
            if not row or not any(c.strip() for c in row):
                continue
            if len(row) != 2:
                raise InvalidInput(
                    f"{path.name} line {n}: expected 2 columns (file,action), got {len(row)}"
                )
            file, action = row
            if n == 1 and (file.strip().lower(), action.strip().lower()) == ("file", "action"):
                continue
            if not file.strip():
                raise InvalidInput(f"{path.name} line {n}: the file column is empty")
            table[_normal_rel(file)] = action.strip()
    except csv.Error as exc:
        raise InvalidInput(f"{path.name}: {exc}") from None
    return table
