"""The key lists of the scenario and study file formats, generated from the code that reads them.

``python -m cosim.app.formats_doc`` rewrites the generated region of
``docs/reference/scenario-format.md`` and of ``docs/reference/study-format.md`` from the key
tables the readers check a file against (:mod:`cosim.scenario.schema`,
:mod:`cosim.scenario.coupling`, :mod:`cosim.sweep.study`): a key the reader accepts is in the
reference, a key it refuses is not. ``--check`` only compares and exits 1 when a page differs
(``tests/test_reference_docs.py`` runs the same comparison). What each key means is the prose
of docs/master.md and docs/sweep.md, which the pages link to.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Sequence
from pathlib import Path

from .exit_status import EXIT_FAILED, EXIT_OK

__all__ = ["COMMAND", "PAGES", "scenario_tables", "study_tables", "render", "page", "main"]

COMMAND = "python -m cosim.app.formats_doc"
"""the command that regenerates the pages (named in them and in the test's message)"""

_DOCS = Path(__file__).resolve().parents[2] / "docs" / "reference"
PAGES = {
    "scenario-keys": _DOCS / "scenario-format.md",
    "study-keys": _DOCS / "study-format.md",
}
"""region name -> the page that holds it"""

#: a table of the reference: (the table as written in a file, its keys, {key: allowed values})
Table = tuple[str, Sequence[str], dict[str, Sequence[str]]]


def _code(values: Sequence[object]) -> str:
    return ", ".join(f"`{v}`" for v in values)


def scenario_tables() -> list[Table]:
    """The tables of a scenario file and the keys the reader accepts in each.

    Returns
    -------
    list of tuple
        ``(table, keys, allowed)``: ``allowed`` maps a key to the values the reader accepts,
        where it accepts a fixed set.
    """
    from ..scenario import coupling as cp, schema as sc

    return [
        ("top level", sc.TOP_KEYS, {}),
        ("[simulation]", sc.SIM_KEYS, {"algorithm": sc.ALGORITHMS}),
        ("[fmus.INSTANCE]", sc.FMU_KEYS, {}),
        ("[[connections]]", sc.CONN_KEYS, {}),
        ("[record]", sc.RECORD_KEYS, {"variables": (sc.ALL_OUTPUTS, "a list of INSTANCE.VAR")}),
        ("[postprocess]", sc.POST_KEYS, {}),
        ("[options.NAME]", sc.OPTION_KEYS, {"simulation": sc.OPTION_SIMULATION_FIELDS}),
        ("[build]", sc.BUILD_KEYS, {}),
        (
            "[coupling]",
            cp.COUPLING_KEYS,
            {
                "algebraic_loops": cp.LOOP_TREATMENTS,
                "method": cp.LOOP_METHODS,
                "acceleration": cp.ACCELERATIONS,
                "on_discard": cp.ON_DISCARD,
                "step_control": cp.STEP_CONTROLS,
            },
        ),
    ]


def study_tables() -> list[Table]:
    """The tables of a study file and the keys the reader accepts in each.

    Returns
    -------
    list of tuple
        ``(table, keys, allowed)``, as :func:`scenario_tables`.
    """
    from ..sweep import study as st

    override = (
        "simulation.FIELD",
        "coupling.FIELD",
        "options.NAME",
        "fmus.INST.step",
        "fmus.INST.parameters.VAR",
        "fmus.INST.inputs.VAR",
        "INST.VAR",
    )
    return [
        ("top level", st._TOP_KEYS, {}),
        ("[study]", st._STUDY_KEYS, {"isolation": st.ISOLATIONS}),
        ("[base], [grid], [[cases]]: override keys", override, {}),
        ("override simulation.FIELD", st.SIM_FIELDS, {}),
        ("override coupling.FIELD", st.STUDY_COUPLING_FIELDS, {}),
        ("[random]", st._RANDOM_KEYS, {}),
        ("[random.parameters] distributions", st.DISTRIBUTIONS, {}),
        ("[metrics.NAME]", (*st.SIGNAL_METRICS, "after"), {}),
        ("[plots]", st._PLOTS_KEYS, {}),
        ("[convergence]", st._CONV_KEYS, {}),
    ]


def _table_lines(tables: list[Table]) -> list[str]:
    lines = ["| table | keys | fixed values |", "|---|---|---|"]
    for name, keys, allowed in tables:
        values = "; ".join(f"`{k}`: {_code(v)}" for k, v in allowed.items())
        lines.append(f"| `{name}` | {_code(keys)} | {values} |")
    return lines


def _begin(name: str) -> str:
    return f"<!-- generated: {name} ({COMMAND}) -->"


def _end(name: str) -> str:
    return f"<!-- end generated: {name} -->"


def render(name: str) -> str:
    """The generated region ``name`` (``scenario-keys`` or ``study-keys``), its markers included.

    Parameters
    ----------
    name : str
        A key of :data:`PAGES`.

    Returns
    -------
    str
        The Markdown text, ending in a newline.
    """
    tables = scenario_tables() if name == "scenario-keys" else study_tables()
    lines = [_begin(name), "", *_table_lines(tables), "", _end(name)]
    return "\n".join(lines) + "\n"


def page(name: str, text: str) -> str:
    """``text`` with its generated region ``name`` replaced by :func:`render`.

    Parameters
    ----------
    name : str
        A key of :data:`PAGES`.
    text : str
        The page's current text, holding the region's two marker lines once each.

    Returns
    -------
    str
        The page with the region regenerated.

    Raises
    ------
    ValueError
        The markers are missing, repeated or out of order.
    """
    begin, end = _begin(name), _end(name)
    first, last = text.find(begin), text.find(end)
    if text.count(begin) != 1 or text.count(end) != 1 or last < first:
        raise ValueError(f"the page needs the lines {begin!r} and {end!r}, once each, in order")
    return text[:first] + render(name) + text[last + len(end) + 1 :]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosim.app.formats_doc [--check]``: regenerate (or compare) both pages.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 up to date (or written), 1 a page differs (``--check``).
    """
    p = argparse.ArgumentParser(prog=COMMAND, description="Regenerate the file-format references.")
    p.add_argument("--check", action="store_true", help="compare only; exit 1 when a page differs")
    args = p.parse_args(argv)
    status = EXIT_OK
    for name, doc in PAGES.items():
        text = doc.read_text(encoding="utf-8")
        new = page(name, text)
        if new == text:
            continue
        if args.check:
            print("\n".join(difflib.unified_diff(text.splitlines(), new.splitlines(), str(doc))))
            print(f"{doc} differs from the readers' key tables: run `{COMMAND}`", file=sys.stderr)
            status = EXIT_FAILED
        else:
            doc.write_text(new, encoding="utf-8")
            print(f"wrote {doc}")
    return status


if __name__ == "__main__":
    sys.exit(main())
