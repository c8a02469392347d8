"""The limits every reader applies before it parses (docs/master.md, "The rules every reader
and refusal follows"), and the strict number syntax of the text formats.

Python's own parsers fail on hostile sizes with a ``RecursionError`` (TOML nested thousands
deep, an expression of thousands of terms) or a bare ``csv.Error`` (a field over 128 KiB);
these checks refuse such input first, with a :class:`~cosim.scenario.schema.ScenarioError` naming the
file, the place and the limit. And ``float()`` accepts text no other reader of a CSV or an
SSV file would (``"1_000"``, ``" 1 "``, ``"infinity"``): :func:`csv_number` and
:func:`xml_double` read numbers as those formats define them.
"""

from __future__ import annotations

import math
import re

from .schema import ScenarioError

__all__ = [
    "MAX_NESTING",
    "MAX_EXPRESSION_CHARS",
    "MAX_CSV_FIELD_CHARS",
    "MAX_CSV_LINE_CHARS",
    "check_toml_nesting",
    "check_expression_length",
    "csv_number",
    "xml_double",
    "xml_integer",
    "CSV_NUMBER_RE",
]

MAX_NESTING = 64
"""the deepest nesting of arrays and inline tables (``[`` and ``{``) a TOML file may have: a
scenario or a study needs 3 or 4; Python's TOML reader recurses once per level and fails
near 1000"""

MAX_EXPRESSION_CHARS = 1000
"""the longest ``{expr = "..."}`` of a study, in characters: an expression of a few keys
needs well under 100; Python's parser recurses once per term and fails near 100 000"""

MAX_CSV_FIELD_CHARS = 65536
"""the longest field of a CSV input, in characters (Python's csv reader stops at 131072 with
a bare error; a column name or a number needs well under 100)"""

MAX_CSV_LINE_CHARS = 1 << 20
"""the longest line of a CSV input, in characters (1 Mi: tens of thousands of columns); the
reader never holds a longer one in memory"""

# TOML's tokens that change what the following characters are: string quotes, comments and
# the brackets whose depth is counted
_TOML_TOKEN = re.compile(r'"""|\'\'\'|["\'#\[\]{}]')
_BASIC_END = re.compile(r'\\.|"|\n', re.S)
_ML_BASIC_END = re.compile(r'\\.|"""', re.S)


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def check_toml_nesting(text: str, source: str, limit: int = MAX_NESTING) -> None:
    """Refuse (ScenarioError) TOML text whose arrays and inline tables nest deeper than
    ``limit``, counted outside strings and comments, before the TOML reader sees it.

    Parameters
    ----------
    text : str
        The TOML document.
    source : str
        What to call it in the message (the file's path).
    limit : int
        The deepest nesting allowed (levels of ``[`` and ``{``).
    """
    depth = 0
    pos = 0
    n = len(text)
    while pos < n:
        m = _TOML_TOKEN.search(text, pos)
        if m is None:
            return
        tok = m.group()
        pos = m.end()
        if tok in "[{":
            depth += 1
            if depth > limit:
                raise ScenarioError(
                    f"{source}: line {_line_of(text, m.start())}: arrays and inline tables "
                    f"nested more than {limit} deep; allowed: at most {limit} levels"
                )
        elif tok in "]}":
            depth = max(depth - 1, 0)  # an unbalanced one is the TOML reader's to report
        elif tok == "#":
            end = text.find("\n", pos)
            pos = n if end < 0 else end + 1
        elif tok == "'''":
            end = text.find("'''", pos)
            pos = n if end < 0 else end + 3
        elif tok == "'":
            end = text.find("'", pos)
            nl = text.find("\n", pos)
            pos = n if end < 0 else (nl + 1 if 0 <= nl < end else end + 1)
        else:  # " or """: escapes hide the quote that follows them
            pattern = _ML_BASIC_END if tok == '"""' else _BASIC_END
            while True:
                e = pattern.search(text, pos)
                if e is None:
                    pos = n
                    break
                pos = e.end()
                if e.group() in ('"', '"""', "\n"):
                    break


def check_expression_length(text: str, where: str, limit: int = MAX_EXPRESSION_CHARS) -> None:
    """Refuse (ScenarioError) an expression longer than ``limit`` characters.

    Parameters
    ----------
    text : str
        The expression.
    where : str
        The place it was given (``file: key``), for the message.
    limit : int
        The longest expression allowed [characters].
    """
    if len(text) > limit:
        raise ScenarioError(
            f"{where}: expr of {len(text)} characters; allowed: at most {limit} characters"
        )


CSV_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
"""a number as CSV readers elsewhere (spreadsheets, numpy, pandas' C parser, fmpy) read one:
decimal digits, an optional point and exponent; no blanks, underscores, hexadecimal or
words (nan, inf, infinity)"""

_XML_DOUBLE_RE = re.compile(
    r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
    r"|[+-]?INF|NaN"
)
_XML_INTEGER_RE = re.compile(r"[+-]?[0-9]+")


def csv_number(text: str) -> float | None:
    """The finite number ``text`` spells in a CSV file, or None if it is not one (see
    :data:`CSV_NUMBER_RE`; a finite literal too large for a float, ``1e400``, is not
    one either).

    Parameters
    ----------
    text : str
        One field of the file, as read (not stripped).
    """
    if CSV_NUMBER_RE.fullmatch(text) is None:
        return None
    v = float(text)
    return v if math.isfinite(v) else None


def xml_double(text: str) -> float | None:
    """The value of an ``xs:double`` (XML Schema: blanks around it collapsed; ``INF``,
    ``-INF`` and ``NaN`` are the only words), or None if ``text`` is not one.

    Parameters
    ----------
    text : str
        The attribute's text.
    """
    t = text.strip(" \t\r\n")
    if _XML_DOUBLE_RE.fullmatch(t) is None:
        return None
    return float(t)


def xml_integer(text: str) -> int | None:
    """The value of an ``xs:int``-like integer (decimal digits, an optional sign, blanks
    around it), or None if ``text`` is not one.

    Parameters
    ----------
    text : str
        The attribute's text.
    """
    t = text.strip(" \t\r\n")
    return int(t) if _XML_INTEGER_RE.fullmatch(t) else None
