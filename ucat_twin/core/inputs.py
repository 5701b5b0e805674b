"""Reading and checking user input: TOML files and one-line messages, shared by the scenario
loader (:mod:`ucat_twin.sim.scenario`) and the campaign loader (:mod:`ucat_twin.campaign.spec`).

Every problem is one line of the form::

    <file>: <field>: <problem> (got <value>; allowed <allowed>)

built by :func:`field_error` into the caller's exception class (a ConfigError). A user's value
is shown by :func:`show` (short, never failing) and every text that reaches a terminal or a file
passes :func:`printable`, the one function that escapes control and separator characters.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
import reprlib
import tomllib
from pathlib import Path
from typing import Any

MAX_FILE_BYTES = 1 << 20
"""largest TOML file read (bytes)."""
MAX_NESTING = 64
"""deepest nesting of tables and arrays in a TOML file (a guard: the scenario format needs 3)."""

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,99}$")
NAME_ALLOWED = "1-100 characters from A-Z a-z 0-9 _ . -, starting with a letter or digit"
DESCRIPTION_MAX = 500
DESCRIPTION_ALLOWED = f"one line of at most {DESCRIPTION_MAX} printable characters (no control characters)"

_repr = reprlib.Repr()
_repr.maxstring = 60
_repr.maxother = 60
_repr.maxlist = 7
_repr.maxtuple = 7
_repr.maxdict = 4
_repr.maxlevel = 3


class _Missing:
    """Stands for a key that is absent, in messages: "(got nothing; ...)"."""

    def __repr__(self) -> str:
        return "nothing"


MISSING = _Missing()


def printable(text: Any) -> str:
    """``text`` with every control or separator character escaped (``\\x1b``, ``\\n``, ``\\u2028``):
    the one escaping function of the package (never a raw control character to a terminal or file)."""
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in str(text))


def show(value: Any) -> str:
    """A short, one-line, never-failing rendering of a user value."""
    if value is MISSING:
        return "nothing"
    try:
        text = _repr.repr(value)
    except Exception:  # e.g. an int too long to print, a broken __repr__, nesting too deep
        text = f"<unprintable {type(value).__name__}>"
    return printable(text)


def field_error(cls: type, file: str, fld: str, problem: str, got: Any = None, allowed: str | None = None, *,
                show_got: bool = True) -> Exception:
    """The one-line error ``<file>: <field>: <problem> (got <value>; allowed <allowed>)`` as an
    instance of ``cls``, carrying ``file``, ``field`` and ``value``."""
    msg = f"{file}: {fld}: {problem}"
    parts = []
    if show_got:
        parts.append(f"got {show(got)}")
    if allowed:
        parts.append(f"allowed {allowed}")
    if parts:
        msg += f" ({'; '.join(parts)})"
    err = cls(printable(msg))
    err.file, err.field, err.value = file, fld, got
    return err


def suggest(word: Any, choices) -> str:
    """'; did you mean 'x'?' or '' (case-insensitive match of the closest allowed word)."""
    if not isinstance(word, str):
        return ""
    lower = {c.lower(): c for c in choices}
    hit = difflib.get_close_matches(word.lower(), list(lower), n=1, cutoff=0.6)
    return f"; did you mean {lower[hit[0]]!r}?" if hit else ""


def key_field(prefix: str, key: Any) -> str:
    """The field name of a key for a message: as written when plain, else shown escaped."""
    plain = isinstance(key, str) and re.fullmatch(r"[A-Za-z0-9_\-]+", key)
    return f"{prefix}{key}" if plain else f"{prefix}{show(key)}"


def nesting(obj: Any, limit: int = MAX_NESTING) -> int:
    """Depth of nested dicts and lists in ``obj``, counted without recursion, up to ``limit + 1``."""
    depth, level = 0, [obj]
    while level and depth <= limit:
        nxt = []
        for o in level:
            if isinstance(o, dict):
                nxt.extend(o.values())
            elif isinstance(o, list):
                nxt.extend(o)
        if not nxt:
            break
        depth += 1
        level = nxt
    return depth


def read_toml(path: Path, shown: str, cls: type, what: str = "file", max_bytes: int = MAX_FILE_BYTES) -> dict:
    """Read and parse one TOML file; every failure (missing, unreadable, too large, not UTF-8,
    a syntax error, nesting deeper than :data:`MAX_NESTING`) is one ``cls`` line naming the file.
    ``what`` names the file in messages ("scenario file", "campaign file")."""
    try:
        if not path.exists():
            raise field_error(cls, shown, "file", f"{what} not found", str(path), "an existing .toml file")
        if not path.is_file():
            raise field_error(cls, shown, "file", "not a regular file", str(path), "an existing .toml file")
        size = path.stat().st_size
        if size > max_bytes:
            raise field_error(cls, shown, "file", "file too large", f"{size} bytes", f"at most {max_bytes} bytes")
        raw = path.read_bytes()
    except cls:
        raise  # already one clean line
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise field_error(cls, shown, "file", f"not a usable path ({exc})", str(path),
                          "an existing .toml file") from None
    except OSError as exc:
        raise field_error(cls, shown, "file", f"cannot read ({exc.strerror or exc})", str(path),
                          "a readable .toml file") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise field_error(cls, shown, f"line {line}", "file is not UTF-8 text", raw[exc.start: exc.start + 4],
                          "UTF-8 encoded TOML") from None
    return parse_toml(text, shown, cls)


def parse_toml(text: str, shown: str, cls: type) -> dict:
    """Parse TOML text (see :func:`read_toml`)."""
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        data = tomllib.loads(text)
    except (ValueError, OverflowError, RecursionError, MemoryError) as exc:
        msg = str(exc) if isinstance(exc, ValueError) else "nesting too deep"
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            where = f"line {m.group(1)}"
            msg = msg[: m.start()].strip() + f" (column {m.group(2)})"
        else:
            where = f"line {text.count(chr(10)) + 1}"
            msg = msg.strip()
        raise field_error(cls, shown, where, f"TOML syntax error: {msg}", show_got=False) from None
    if nesting(data) > MAX_NESTING:
        raise field_error(cls, shown, "file", "tables and arrays nested too deep", show_got=False,
                          allowed=f"at most {MAX_NESTING} levels")
    return data


def check_name(cls: type, file: str, name: Any, what: str = "name") -> str:
    """A scenario's or campaign's name (:data:`NAME_RE`)."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise field_error(cls, file, "name", f"not a valid {what}", name, NAME_ALLOWED)
    return name


def check_description(cls: type, file: str, description: Any) -> str:
    """One line of at most :data:`DESCRIPTION_MAX` printable characters: a newline, a terminal
    escape (ESC, BEL), a U+2028 line separator or a tab is refused, never written raw anywhere."""
    if not isinstance(description, str):
        raise field_error(cls, file, "description", f"wrong type, expected a string, not "
                          f"{type(description).__name__}", description, DESCRIPTION_ALLOWED)
    if "\n" in description or "\r" in description or len(description) > DESCRIPTION_MAX:
        raise field_error(cls, file, "description", f"must be one line of at most {DESCRIPTION_MAX} characters",
                          description, DESCRIPTION_ALLOWED)
    bad = next((ch for ch in description if not ch.isprintable()), None)
    if bad is not None:
        raise field_error(cls, file, "description", f"holds the control or separator character U+{ord(bad):04X}",
                          description, DESCRIPTION_ALLOWED)
    return description


def content_digest(data: Any) -> str:
    """sha256 of a parsed file's canonical JSON (sorted keys): the same content gives the same
    digest whatever its comments, spacing, key order or quoting."""
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


__all__ = ["DESCRIPTION_ALLOWED", "MAX_FILE_BYTES", "MAX_NESTING", "MISSING", "NAME_ALLOWED", "NAME_RE",
           "check_description", "check_name", "content_digest", "field_error", "key_field", "nesting", "parse_toml",
           "printable", "read_toml", "show", "suggest"]
