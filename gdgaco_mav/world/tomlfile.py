"""Read a TOML file and remember on which line each table and key stands.

``tomllib`` gives no line numbers, yet a user wants ``obstacles.toml:14: [[cylinder]] #2
radius_m: must be > 0``. :class:`TomlDoc` parses the file with ``tomllib`` and scans the text
for table headers (``[name]``, ``[[name]]``) and ``key =`` lines, so errors can point at them.
The scan understands what obstacle and scenario files use: headers, one key per line, values
(arrays, inline tables) that may span lines. Keys it cannot place fall back to the table's line.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gdgaco_mav.errors import WorldFileError
from gdgaco_mav.fileio import read_text

_ARRAY_HEADER = re.compile(r"^\s*\[\[\s*([A-Za-z0-9_.\-]+)\s*\]\]")
_TABLE_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-]+)\s*\]")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")
_LINE_IN_ERR = re.compile(r"line (\d+)")


@dataclass(slots=True)
class TomlDoc:
    """A parsed TOML file with the lines of its tables and keys."""

    path: Path
    data: dict[str, Any]
    #: (table name, index in its array or -1 for a plain table / top level "") → line
    table_lines: dict[tuple[str, int], int] = field(default_factory=dict)
    key_lines: dict[tuple[str, int, str], int] = field(default_factory=dict)

    @classmethod
    def read(cls, path: str | Path) -> "TomlDoc":
        p = Path(path)
        text = read_text(p, error=WorldFileError)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            m = _LINE_IN_ERR.search(str(exc))
            line = f":{m.group(1)}" if m else ""
            raise WorldFileError(f"{p}{line}: invalid TOML: {exc}") from None
        except RecursionError:  # tomllib parses nested arrays/tables recursively
            raise WorldFileError(f"{p}: invalid TOML: nested too deeply") from None
        doc = cls(path=p, data=data)
        doc._scan(text)
        return doc

    def _scan(self, text: str) -> None:
        counts: dict[str, int] = {}
        current: tuple[str, int] = ("", -1)
        depth = 0  # bracket depth of a value spanning lines
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = _strip_comment(raw)
            if depth == 0:
                m = _ARRAY_HEADER.match(line)
                if m:
                    name = m.group(1)
                    idx = counts.get(name, 0)
                    counts[name] = idx + 1
                    current = (name, idx)
                    self.table_lines[current] = lineno
                    continue
                m = _TABLE_HEADER.match(line)
                if m:
                    current = (m.group(1), -1)
                    self.table_lines[current] = lineno
                    continue
                m = _KEY.match(line)
                if m:
                    self.key_lines.setdefault((current[0], current[1], m.group(1)), lineno)
            depth += _bracket_balance(line)
            depth = max(depth, 0)

    def line_of(self, table: str, index: int = -1, key: str | None = None) -> int | None:
        """Line of ``key`` in table ``table`` (``index`` for arrays of tables), else of the table."""
        if key is not None and (table, index, key) in self.key_lines:
            return self.key_lines[(table, index, key)]
        return self.table_lines.get((table, index))

    def where(self, table: str, index: int = -1, key: str | None = None) -> str:
        """``path:line: [table] key`` prefix for an error message."""
        line = self.line_of(table, index, key)
        loc = f"{self.path}:{line}" if line else f"{self.path}"
        if table == "":
            head = ""
        elif index >= 0:
            head = f" [[{table}]] #{index + 1}"
        else:
            head = f" [{table}]"
        return f"{loc}:{head}{' ' + key if key else ''}"

    def error(self, table: str, index: int, key: str | None, problem: str) -> WorldFileError:
        return WorldFileError(f"{self.where(table, index, key)}: {problem}")


def _short_repr(v: Any, keep: int = 40) -> str:
    """``repr(v)`` cut to one short line (a value may be a 10 000-element array)."""
    text = repr(v)
    return text if len(text) <= keep else text[:keep] + "..."


def _strip_comment(line: str) -> str:
    out = []
    quote = ""
    for ch in line:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            break
        out.append(ch)
    return "".join(out)


def _bracket_balance(line: str) -> int:
    """Net opening brackets/braces in the value part of a line (outside strings)."""
    if "=" in line:
        line = line.split("=", 1)[1]
    bal = 0
    quote = ""
    for ch in line:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            bal += 1
        elif ch in "]}":
            bal -= 1
    return bal


# --- typed access with located errors -----------------------------------------------------
class Table:
    """One table of a :class:`TomlDoc` with typed getters that raise located errors."""

    def __init__(self, doc: TomlDoc, name: str, index: int, values: dict[str, Any]) -> None:
        self.doc = doc
        self.name = name
        self.index = index
        self.values = values
        self.used: set[str] = set()

    @property
    def line(self) -> int | None:
        return self.doc.line_of(self.name, self.index)

    def where(self, key: str | None = None) -> str:
        return self.doc.where(self.name, self.index, key)

    def error(self, key: str | None, problem: str) -> WorldFileError:
        return self.doc.error(self.name, self.index, key, problem)

    def check_keys(self, known: set[str] | frozenset[str]) -> None:
        for key in self.values:
            if key not in known:
                raise self.error(key, f"unknown key (known: {', '.join(sorted(known))})")

    def has(self, key: str) -> bool:
        return key in self.values

    def float(self, key: str, default: float | None = None, *, required: bool = False,
              lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float | None:
        if key not in self.values:
            if required:
                raise self.error(None, f"{key}: missing required key")
            return default
        v = self.values[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(key, f"expected a number, got {type(v).__name__} {_short_repr(v)}")
        try:
            v = float(v)
        except OverflowError:  # an integer such as 10**400
            raise self.error(key, "number too large") from None
        if not math.isfinite(v):
            raise self.error(key, f"expected a finite number, got {v!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.error(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise self.error(key, f"must be <= {hi:g}, got {v:g}")
        return v

    def int(self, key: str, default: int | None = None, *, required: bool = False,
            lo: int | None = None, hi: int | None = None) -> int | None:
        if key not in self.values:
            if required:
                raise self.error(None, f"{key}: missing required key")
            return default
        v = self.values[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, f"expected an integer, got {type(v).__name__} {_short_repr(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.error(key, f"must be in [{lo}, {hi}], got {v}")
        return v

    def str(self, key: str, default: str | None = None, *, required: bool = False,
            choices: tuple[str, ...] | None = None, name: bool = False) -> str | None:
        """A string; with ``name`` an identifier a user can read back: 1..64 printable
        characters, not only blanks (``id = ""`` is refused)."""
        if key not in self.values:
            if required:
                raise self.error(None, f"{key}: missing required key")
            return default
        v = self.values[key]
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {type(v).__name__} {_short_repr(v)}")
        if name and not (v.strip() and len(v) <= 64 and v.isprintable()):
            raise self.error(key, f"expected a name of 1 to 64 printable characters, got {_short_repr(v)}")
        if choices is not None and v not in choices:
            raise self.error(key, f"expected one of {', '.join(repr(c) for c in choices)}, got {_short_repr(v)}")
        return v

    def bool(self, key: str, default: bool) -> bool:
        if key not in self.values:
            return default
        v = self.values[key]
        if not isinstance(v, bool):
            raise self.error(key, f"expected true or false, got {type(v).__name__} {_short_repr(v)}")
        return v

    def latlon(self, key: str, *, required: bool = True) -> tuple[float, float] | None:
        """A ``[lat_deg, lon_deg]`` pair."""
        if key not in self.values:
            if required:
                raise self.error(None, f"{key}: missing required key ([lat_deg, lon_deg])")
            return None
        return check_latlon(self, key, self.values[key])


def check_latlon(table: Table, key: str, v: Any) -> tuple[float, float]:
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in v)):
        raise table.error(key, f"expected [lat_deg, lon_deg], got {_short_repr(v)}")
    lat, lon = float(v[0]), float(v[1])
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise table.error(key, f"latitude must be within ±90°, got {lat!r}")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise table.error(key, f"longitude must be within ±180°, got {lon!r}")
    return lat, lon


def tables(doc: TomlDoc, name: str) -> list[Table]:
    """The tables of array ``[[name]]`` (a single ``[name]`` table is an error)."""
    raw = doc.data.get(name)
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise doc.error(name, -1, None, f"expected an array of tables ([[{name}]])")
    return [Table(doc, name, i, t) for i, t in enumerate(raw)]


def table(doc: TomlDoc, name: str, *, required: bool = False) -> Table:
    raw = doc.data.get(name)
    if raw is None:
        if required:
            raise WorldFileError(f"{doc.path}: [{name}]: missing required table")
        raw = {}
    if not isinstance(raw, dict):
        raise doc.error(name, -1, None, f"expected a table ([{name}])")
    return Table(doc, name, -1, raw)
