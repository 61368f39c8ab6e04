"""Where a key or a table is in a TOML text: the one line locator of every TOML reader's messages.

:class:`TomlLocator` answers "which line holds ``key`` in the ``i``-th ``[[table]]``" for the error
messages of the input, event, measured-data, design and study readers (tomllib gives values, not lines).
Strings and comments are blanked first (their brackets and ``=`` are not TOML structure), keeping every
character's position.
"""

from __future__ import annotations

import re

from engsim.io.validate import split_lines

__all__ = ["TomlLocator", "blank_strings_and_comments"]

#: strings and comments, whose brackets and '=' are not TOML structure
_STRING_OR_COMMENT = re.compile(r'"""[\s\S]*?"""(?!")|\'\'\'[\s\S]*?\'\'\'(?!\')|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*')
_NOT_NEWLINE = re.compile(r"[^\n]")
_TABLE_HEADER = re.compile(r"^[ \t]*\[\[?[ \t]*([A-Za-z0-9_.\- \t]*?)[ \t]*\]\]?")
_KEY = re.compile(r"^[ \t]*([A-Za-z0-9_-]+)[ \t]*[=.]")


def _blank(m) -> str:
    return _NOT_NEWLINE.sub(" ", m.group())


def blank_strings_and_comments(text: str) -> str:
    """``text`` with every string and comment replaced by spaces (line breaks and positions kept)."""
    return _STRING_OR_COMMENT.sub(_blank, text)


class TomlLocator:
    """Finds the line of a key in the TOML text, for error messages.

    The index is built on the first question, once (linear in the file), so a
    file that reads cleanly never pays for it.
    """

    def __init__(self, text):
        self.text = text
        self._top = self._tables = None

    def _build(self):
        cleaned = blank_strings_and_comments(self.text)
        top, tables, current, depth = {}, {}, None, 0
        for no, line in enumerate(split_lines(cleaned), start=1):
            if depth == 0:
                m = _TABLE_HEADER.match(line) if line.lstrip(" \t").startswith("[") else None
                if m:
                    current = {}
                    tables.setdefault(m.group(1).strip(), []).append((no, current))
                else:
                    k = _KEY.match(line)
                    if k:
                        (top if current is None else current).setdefault(k.group(1), no)
            depth = max(0, depth + line.count("[") + line.count("{") - line.count("]") - line.count("}"))
        self._top, self._tables = top, tables

    def find(self, table=None, index=None, key=None):
        """Line of ``key`` in the ``index``-th ``[table]`` / ``[[table]]`` (the table's header line when the key
        is not there; the top-level ``table = ...`` line for an inline table), or of a top-level ``key``."""
        if self._top is None:
            self._build()
        if table is None:
            return self._top.get(key) if key is not None else None
        occ = self._tables.get(table, [])
        i = 0 if index is None else index
        if i < len(occ):
            line, keys = occ[i]
            return keys.get(key, line) if key is not None else line
        return self._top.get(table)

    def find_in(self, parent, index, table, key=None):
        """Line of ``key`` in the ``[table]`` that lies inside the ``index``-th ``[[parent]]`` (its header when
        the key is not there), or None when there is no such table."""
        if self._top is None:
            self._build()
        occ = self._tables.get(parent, [])
        if index < len(occ):
            start = occ[index][0]
            stop = occ[index + 1][0] if index + 1 < len(occ) else float("inf")
            for line, keys in self._tables.get(table, []):
                if start < line < stop:
                    return keys.get(key, line) if key is not None else line
        return None

    def find_sub(self, parent, index, sub, key=None):
        """Line of ``key`` in the ``[parent.sub]`` table of the ``index``-th ``[[parent]]`` (its header when the key is
        not there), else of ``sub = ...`` in that ``[[parent]]`` (an inline table)."""
        line = self.find_in(parent, index, f"{parent}.{sub}", key)
        return self.find(parent, index, sub) if line is None else line

    def headers(self, table) -> list:
        """Lines of the ``[table]`` / ``[[table]]`` headers, in order (empty when the file has none)."""
        if self._top is None:
            self._build()
        return [line for line, _ in self._tables.get(table, [])]
