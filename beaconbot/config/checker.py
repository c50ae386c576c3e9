"""What a scenario error is and where it points: `ScenarioError(file, key, reason)`, the
typed checks of a scenario table that raise it (`_Checker`), and the line of a dotted key
in the TOML text (`_locate`, which gives the error its ` (line N)`).

The table parsers (`beaconbot.config.tables`, `beaconbot.config.faults_table`) check
values through a `_Checker`; `beaconbot.config.load` reads the file and attaches the line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from beaconbot.errors import BeaconbotError


class ScenarioError(BeaconbotError):
    """A scenario file is wrong: which file, which key, and why."""

    def __init__(self, file: str | Path, key: str, reason: str, lineno: int | None = None):
        """file, dotted key, reason; lineno (1-based) where known."""
        self.file = str(file)
        self.key = key
        self.reason = reason
        self.lineno = lineno
        super().__init__(self.line())

    def line(self) -> str:
        """`file: key: reason (line N)` on one line."""
        where = f" (line {self.lineno})" if self.lineno else ""
        return f"{self.file}: {self.key}: {self.reason}{where}".replace("\n", " ")


class _Checker:
    """Typed checks of one file's values: each returns the value (converted) or raises
    ScenarioError naming the file, the dotted key and the reason."""

    def __init__(self, file: str):
        """Checks for values of `file` (the name every error carries)."""
        self.file = file

    def fail(self, key: str, reason: str):
        """Raise ScenarioError(file, key, reason) (its line is found later, from the text)."""
        raise ScenarioError(self.file, key, reason)

    def table(self, doc: Any, key: str) -> dict:
        """doc, which must be a table."""
        if not isinstance(doc, dict):
            self.fail(key, f"must be a table, got {_tname(doc)}")
        return doc

    def keys(self, table: dict, prefix: str, allowed: tuple[str, ...]):
        """Refuse the first key of `table` that is not in `allowed`."""
        for k in table:
            if k not in allowed:
                where = f"{prefix}.{k}" if prefix else k
                self.fail(where, f"unknown key; valid keys here: {', '.join(allowed)}")

    def number(self, value: Any, key: str, *, positive=False, nonneg=False,
               lo=None, hi=None, lo_open=False, hi_open=False) -> float:
        """A finite number as float, within the bounds given (lo/hi closed unless *_open)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_tname(value)}")
        try:
            x = float(value)
        except OverflowError:       # an integer of hundreds of digits
            self.fail(key, f"must be finite, got an integer of {len(str(abs(value)))} digits")
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {value!r}")
        if positive and not x > 0:
            self.fail(key, f"must be > 0, got {value!r}")
        if nonneg and x < 0:
            self.fail(key, f"must be >= 0, got {value!r}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo}, got {value!r}")
        if hi is not None and (x >= hi if hi_open else x > hi):
            self.fail(key, f"must be {'<' if hi_open else '<='} {hi}, got {value!r}")
        return x

    def integer(self, value: Any, key: str, *, lo: int | None = None,
                hi: int = 2**63 - 1) -> int:
        """An integer (not a boolean), >= lo if given, <= hi (default: what a 64-bit
        integer holds)."""
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_tname(value)}")
        if lo is not None and value < lo:
            self.fail(key, f"must be >= {lo}, got {_short(value)}")
        if value > hi:
            self.fail(key, f"must be <= {hi}, got {_short(value)}")
        return int(value)

    def boolean(self, value: Any, key: str) -> bool:
        """true or false."""
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {_tname(value)}")
        return value

    def string(self, value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
        """A string, one of `choices` if given."""
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {_tname(value)}")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def vector(self, value: Any, key: str, n: int) -> tuple[float, ...]:
        """A list of n numbers as a tuple of floats (each checked as key[i])."""
        if not isinstance(value, list) or len(value) != n:
            self.fail(key, f"must be a list of {n} numbers, got {_short(value)}")
        return tuple(self.number(x, f"{key}[{i}]") for i, x in enumerate(value))


def _tname(v: Any) -> str:
    """The type of v as an error message names it ("a table", "an integer")."""
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(v), type(v).__name__)


def _short(v: Any) -> str:
    """repr(v), cut to 40 characters."""
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."



_NAME_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.-\"' \t")
_KEY_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def _header(raw: str) -> tuple[str, str] | None:
    """("[" or "[[", the table's name) of a table header line, or None. A plain scan:
    the regular expression it replaces backtracked cubically on a line of spaces."""
    s = raw.strip()
    if not s.startswith("["):
        return None
    kind = "[[" if s.startswith("[[") else "["
    end = s.find("]", len(kind))
    if end < 0:
        return None
    name, rest = s[len(kind):end], s[end + 1:]
    if kind == "[[":
        if not rest.startswith("]"):
            return None
        rest = rest[1:]
    rest = rest.strip()
    if (rest and not rest.startswith("#")) or not name.strip() or set(name) - _NAME_CHARS:
        return None
    return kind, name.strip()


def _assigned(raw: str) -> str | None:
    """The bare key a `key = value` line assigns, or None."""
    s = raw.lstrip()
    k = 0
    while k < len(s) and s[k] in _KEY_CHARS:
        k += 1
    if k == 0 or not s[k:].lstrip(" \t").startswith("="):
        return None
    return s[:k]


def _locate(text: str, key: str) -> int | None:
    """Line number (1-based) of a dotted key such as `beacons[2].pos[1]` or `camera.rate_hz`
    in TOML text, or of the nearest enclosing key or table that is written out; None if
    none is (tomllib gives positions only for syntax errors, so this reads the text)."""
    where: dict[str, int] = {}
    table, counts = "", {}
    for n, raw in enumerate(text.splitlines(), 1):
        h = _header(raw)
        if h:
            name = h[1].replace('"', "").replace("'", "")
            if h[0] == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = f"{name}[{counts[name]}]"
                where.setdefault(name, n)
            else:
                table = name
            where.setdefault(table, n)
            continue
        a = _assigned(raw)
        if a:
            full = f"{table}.{a}" if table else a
            where.setdefault(full, n)
    k = key
    while k:
        if k in where:
            return where[k]
        cut = max(k.rfind("."), k.rfind("["))
        if cut <= 0:
            break
        k = k[:cut]
    return None

