"""The variable tables of ``docs/interface.md``, generated from the built FMUs' modelDescriptions.

``python -m cosim.app.interface_doc`` rewrites every generated block of the document from the
FMUs in ``build/fmus`` (after ``cosim build``); ``--check`` only compares and exits 1 when the
document and the FMUs differ (tests/test_interface_doc.py runs the same comparison). A block is
written between the two lines::

    <!-- generated from BiglidePlant.fmu: python -m cosim.app.interface_doc -->
    ...
    <!-- end of generated BiglidePlant.fmu -->

Indexed families of structured names (FMI 2.0, section 2.2.9: ``K[1,2,3]``, ``P[4,5]``) are one
row each: the index ranges, the number of variables, the value references, and what the members
share (a unit that depends on one index is listed along that index), so that a family of a
hundred parameters stays one line and regenerating after a new family is one command.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK

__all__ = ["Row", "rows_of", "variable_table", "generated_blocks", "render", "renumbered", "main"]

BEGIN = re.compile(
    r"^<!-- generated from (?P<fmu>[\w.-]+\.fmu): python -m cosim\.app\.interface_doc -->$"
)
END = "<!-- end of generated {fmu} -->"
HEADER = (
    "| variable | value reference | causality | variability | type | unit | start | description |",
    "|---|---|---|---|---|---|---|---|",
)
_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<index>\d+(?:,\d+)*)\]$")
_LETTERS = ("i", "j", "k", "l", "m", "n")


@dataclass(frozen=True)
class Row:
    """One line of a variable table: a scalar variable or an indexed family.

    Attributes
    ----------
    name : str
        The variable's name, or the family's pattern (``K[i,j,k]``).
    vr : str
        The value reference, or the family's (``60..107``, contiguous, or ``60, 62, ...``).
    causality, variability, type, unit, start, description : str
        As the modelDescription says (a family: what its members share, see
        :func:`rows_of`).
    """

    name: str
    vr: str
    causality: str
    variability: str
    type: str
    unit: str
    start: str
    description: str

    def line(self) -> str:
        """The row as a Markdown table line (``|`` in the texts escaped)."""
        cells = [f"`{self.name}`", self.vr, self.causality, self.variability, self.type]
        cells += [self.unit, self.start, self.description]
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def _unit(v) -> str:
    unit = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType else None)
    return unit or ""


def _scalar(v) -> Row:
    start = "" if v.start is None else str(v.start)
    return Row(
        v.name,
        str(v.valueReference),
        v.causality or "",
        v.variability or "",
        v.type,
        _unit(v),
        start,
        " ".join((v.description or "").split()),
    )


def _shared(values: list[str], indices: list[tuple[int, ...]], what: str) -> str:
    """What the members of a family have for one column: the common value; or, when it
    depends on one index only, the values along it (``by k: a, b, c``); else ``varies``."""
    if len(set(values)) == 1:
        return values[0]
    for p in range(len(indices[0])):
        along: dict[int, str] = {}
        if all(along.setdefault(ix[p], val) == val for ix, val in zip(indices, values)):
            listed = ", ".join(along[k] or "1" for k in sorted(along))
            return f"by {_LETTERS[p]}: {listed}"
    return f"varies ({what} of each member in the FMU)"


def _vr_range(vrs: list[int]) -> str:
    vrs = sorted(vrs)
    if vrs == list(range(vrs[0], vrs[-1] + 1)):
        return f"{vrs[0]}..{vrs[-1]}"
    return ", ".join(str(v) for v in vrs[:3]) + f", ... ({len(vrs)} values, {vrs[0]}..{vrs[-1]})"


def _indices(name: str) -> tuple[int, ...]:
    m = _INDEXED.match(name)
    assert m is not None, name  # a family's members are the names that matched
    return tuple(int(x) for x in m["index"].split(","))


def _family(base: str, members: list) -> Row:
    indices = [_indices(v.name) for v in members]
    rank = len(indices[0])
    letters = _LETTERS[:rank]
    ranges = []
    for p, letter in enumerate(letters):
        seen = sorted({ix[p] for ix in indices})
        ranges.append(f"{letter} = {seen[0]}..{seen[-1]}")
    full = 1
    for p in range(rank):
        full *= len({ix[p] for ix in indices})
    count = f"{len(members)} variables" + (", every combination" if full == len(members) else "")
    rows = [_scalar(v) for v in members]
    descriptions = [r.description for r in rows]
    description = (
        descriptions[0]
        if len(set(descriptions)) == 1
        else (f"{descriptions[0]} ({members[0].name}; the others alike)")
    )
    return Row(
        f"{base}[{','.join(letters)}]",
        _vr_range([v.valueReference for v in members]),
        _shared([r.causality for r in rows], indices, "causality"),
        _shared([r.variability for r in rows], indices, "variability"),
        _shared([r.type for r in rows], indices, "type"),
        _shared([r.unit for r in rows], indices, "unit"),
        _shared([r.start for r in rows], indices, "start"),
        f"{', '.join(ranges)} ({count}): {description}",
    )


def rows_of(model_description) -> list[Row]:
    """The rows of an FMU's variable table, in value-reference order (a family at its first
    member).

    Parameters
    ----------
    model_description : fmpy.model_description.ModelDescription
        The FMU's modelDescription (``fmpy.read_model_description``).

    Returns
    -------
    list of Row
        One per scalar variable, one per indexed family (names ``base[i,...]`` with the same
        base and number of indices).
    """
    variables = sorted(model_description.modelVariables, key=lambda v: v.valueReference)
    families: dict[tuple[str, int], list] = {}
    order: list = []
    for v in variables:
        m = _INDEXED.match(v.name)
        if m is None:
            order.append(v)
            continue
        key = (m["base"], m["index"].count(",") + 1)
        if key not in families:
            families[key] = []
            order.append(key)
        families[key].append(v)
    return [
        _family(item[0], families[item]) if isinstance(item, tuple) else _scalar(item)
        for item in order
    ]


def variable_table(fmu: str | Path) -> list[str]:
    """The lines of an FMU's generated block: a summary line and its variable table.

    Parameters
    ----------
    fmu : str or Path
        The FMU file.

    Returns
    -------
    list of str
        Markdown lines.
    """
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)  # the tables, not a validation
    rows = rows_of(md)
    by_causality: dict[str, int] = {}
    for v in md.modelVariables:
        by_causality[v.causality] = by_causality.get(v.causality, 0) + 1
    counts = ", ".join(f"{n} {c}" for c, n in sorted(by_causality.items()))
    summary = (
        f"`{md.modelName}`: FMI {md.fmiVersion} co-simulation, "
        f"{len(md.modelVariables)} variables ({counts}), {len(rows)} rows."
    )
    return [summary, "", *HEADER, *(r.line() for r in rows)]


def generated_blocks(text: str) -> list[tuple[str, int, int]]:
    """The generated blocks of a document: ``(FMU file name, first line, end line)``, lines
    0-based, the block's own lines between them (ValueError for a block without its end)."""
    lines = text.splitlines()
    out = []
    for k, line in enumerate(lines):
        m = BEGIN.match(line)
        if m is None:
            continue
        end = END.format(fmu=m["fmu"])
        try:
            stop = lines.index(end, k + 1)
        except ValueError:
            raise ValueError(f"line {k + 1}: {m['fmu']}: no {end!r} after it") from None
        out.append((m["fmu"], k, stop))
    return out


def render(text: str, fmu_dir: str | Path) -> str:
    """The document ``text`` with every generated block rewritten from ``fmu_dir``.

    Parameters
    ----------
    text : str
        The document.
    fmu_dir : str or Path
        The directory of the built FMUs the blocks name.

    Returns
    -------
    str
        The document as it should be (the same text where nothing changed).
    """
    lines = text.splitlines()
    for fmu, first, stop in reversed(generated_blocks(text)):
        path = Path(fmu_dir) / fmu
        if not path.is_file():
            raise FileNotFoundError(f"{path}: not built (cosim build)")
        lines[first + 1 : stop] = ["", *variable_table(path), ""]
    return "\n".join(lines) + "\n"


def _references(text: str) -> dict[tuple[str, str], str]:
    """``{(FMU, variable or family): value reference(s)}`` of the generated tables of a
    document."""
    lines = text.splitlines()
    out = {}
    for fmu, first, stop in generated_blocks(text):
        for line in lines[first + 1 : stop]:
            m = re.match(r"^\| `([^`]+)` \| ([^|]+) \|", line)
            if m:
                out[(fmu, m[1])] = m[2].strip()
    return out


def renumbered(old: str, new: str) -> list[str]:
    """The variables whose value reference differs between two versions of the document
    (a break of the interface for an importer that cached them), as messages.

    Parameters
    ----------
    old, new : str
        The document before and after :func:`render`.

    Returns
    -------
    list of str
        ``"FMU: name: value reference A -> B"``, one per variable (or family) in both.
    """
    a, b = _references(old), _references(new)
    return [
        f"{k[0]}: {k[1]}: value reference {a[k]} -> {b[k]}" for k in a if k in b and a[k] != b[k]
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosim.app.interface_doc [--fmus DIR] [--doc FILE] [--check]``.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 the document is (now) up to date; 1 ``--check`` found a difference (printed as a
        diff); 2 an FMU or the document is missing or a block has no end.
    """
    from .robot import REPO

    p = argparse.ArgumentParser(
        prog="python -m cosim.app.interface_doc",
        description="Rewrite the generated variable tables of docs/interface.md from the built "
        "FMUs (or, with --check, report whether they differ).",
    )
    # a tool of the repository (docs/interface.md is in it): its own build folder
    p.add_argument("--fmus", default=str(REPO / "build" / "fmus"), metavar="DIR", help="built FMUs")
    p.add_argument("--doc", default=str(REPO / "docs" / "interface.md"), metavar="FILE")
    p.add_argument("--check", action="store_true", help="compare only; exit 1 if they differ")
    args = p.parse_args(argv)
    doc = Path(args.doc)
    try:
        text = doc.read_text(encoding="utf-8")
        new = render(text, args.fmus)
    except (OSError, ValueError) as e:
        print(f"interface_doc: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if new == text:
        return EXIT_OK
    for change in renumbered(text, new):
        print(f"interface_doc: warning: {change} (existing references must stay)", file=sys.stderr)
    if args.check:
        diff = difflib.unified_diff(
            text.splitlines(), new.splitlines(), str(doc), "from the FMUs", lineterm="", n=0
        )
        print("\n".join(diff))
        return EXIT_FAILED
    doc.write_text(new, encoding="utf-8")
    print(f"rewrote the generated tables of {doc}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
