"""A study's summary table beside sweep.csv: ``summary.md`` and ``summary.html``, one row per
run with the swept values, the status and the metrics, every column headed by its words and
unit (:mod:`cosim.sweep.labels`), numbers to four significant digits. sweep.csv keeps every
column at full precision; the summary is what a reader looks at first."""

from __future__ import annotations

import html
import math
from pathlib import Path

from .journal import atomic_write
from .labels import axis_labels
from .study import Study

__all__ = ["SUMMARY_MD", "SUMMARY_HTML", "write_summary"]

SUMMARY_MD = "summary.md"
SUMMARY_HTML = "summary.html"


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def summary_columns(df, study: Study, metrics: list[str]) -> list[str]:
    """The summary's columns: the swept keys, ``status``, then the metrics in the table."""
    swept = [k for k in study.swept if k in df.columns]
    return [*swept, *(["status"] if "status" in df.columns else []), *metrics]


def write_summary(df, study: Study, out: Path, metrics: list[str]) -> list[Path]:
    """Write ``summary.md`` and ``summary.html`` into ``out``.

    Parameters
    ----------
    df : pandas.DataFrame
        The study's table (sweep.csv's rows).
    study : cosim.sweep.Study
        The study (its swept keys, scenario and ``[metrics]``).
    out : pathlib.Path
        The study's output directory.
    metrics : list of str
        The metric columns to show (those of the table's figures).

    Returns
    -------
    list of pathlib.Path
        The two files written.
    """
    metrics = [m for m in metrics if m in df.columns]
    columns = summary_columns(df, study, metrics)
    keys = [c for c in columns if c in study.swept]
    names = [k for k in keys if not _numeric(df[k].dropna())]
    labels = axis_labels(study, keys, metrics, categorical=names)
    labels["status"] = "status"
    heads = [labels.get(c, c) for c in columns]
    rows = [[_cell(v) for v in r] for r in df[columns].itertuples(index=False, name=None)]
    title = f"{study.name}: {len(rows)} run(s)"
    md = [f"# {title}", ""]
    if study.description:
        md += [study.description, ""]
    md += ["| " + " | ".join(h.replace("|", "\\|") for h in heads) + " |"]
    md += [
        "|" + "|".join("---" if c in ("status", *study.swept) else "---:" for c in columns) + "|"
    ]
    md += ["| " + " | ".join(v.replace("|", "\\|") for v in r) + " |" for r in rows]
    page = [
        "<!DOCTYPE html>",
        '<html><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        "<style>table{border-collapse:collapse;font:13px sans-serif}"
        "td,th{border:1px solid #ccc;padding:2px 6px}td.n{text-align:right}</style>",
        "</head><body>",
        f"<h1>{html.escape(title)}</h1>",
        *([f"<p>{html.escape(study.description)}</p>"] if study.description else []),
        "<table><thead><tr>"
        + "".join(f"<th>{html.escape(h)}</th>" for h in heads)
        + "</tr></thead>",
        "<tbody>",
        *(
            "<tr>"
            + "".join(
                f'<td class="n">{html.escape(v)}</td>'
                if c in metrics
                else f"<td>{html.escape(v)}</td>"
                for c, v in zip(columns, r)
            )
            + "</tr>"
            for r in rows
        ),
        "</tbody></table></body></html>",
    ]
    out = Path(out)
    written = []
    for name, text in ((SUMMARY_MD, "\n".join(md) + "\n"), (SUMMARY_HTML, "\n".join(page) + "\n")):
        atomic_write(out / name, lambda p, text=text: p.write_text(text, encoding="utf-8"))
        written.append(out / name)
    return written
