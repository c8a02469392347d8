"""The mutation score from mutmut's verdicts, written where the contributors' page reads it.

``bash scripts/mutation.sh`` runs this after mutmut: it reads the verdicts mutmut keeps under
``mutants/`` (one ``<file>.meta`` per mutated file), merges them into
``docs/mutation-results.json`` (a module's entry is replaced only when ``mutants/`` holds
verdicts for it, so a run over some modules keeps the others' recorded results), and rewrites
the generated part of ``docs/mutation.md`` (the table of scores and the survivors' list, with
the reasons kept in ``docs/mutation-survivors.toml``). Nothing here is typed by hand into the
page: ``tests/test_mutation_survivors.py`` checks that the page is what this script renders
from the results file, and that every survivor in it has a reason.

The score of a module is ``detected / mutants``: detected are the mutants the tests killed
(a test failed) or timed out on (the mutant made a test hang); every other mutant, those that
no test covers included, counts against the score. A module whose run was stopped before
every mutant was tried is shown as partial, and kept out of the total and of the survivors'
list: mutmut tries the mutants with the fewest tests first, so a partial score is not that of
the module.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import fnmatch
import json
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "mutation-results.json"
REASONS = ROOT / "docs" / "mutation-survivors.toml"
PAGE = ROOT / "docs" / "mutation.md"
BEGIN = "<!-- mutation-report: begin (written by scripts/mutation_report.py) -->"
END = "<!-- mutation-report: end -->"

#: mutmut's exit code of a mutant's test run -> the verdict (mutmut.stats.status_by_exit_code)
VERDICTS: dict[int | None, str] = {
    1: "killed",
    3: "killed",
    0: "survived",
    5: "no tests",
    33: "no tests",
    34: "skipped",
    35: "suspicious",
    36: "timeout",
    37: "caught by type check",
    -24: "timeout",
    24: "timeout",
    152: "timeout",
    255: "timeout",
    -11: "segfault",
    -9: "segfault",
    2: "interrupted",
    None: "not checked",
}
#: the verdicts that count as detected (see the module docstring)
DETECTED = ("killed", "timeout")


def verdict(exit_code: int | None) -> str:
    """mutmut's verdict for ``exit_code`` (an unknown code is suspicious, as in mutmut)."""
    return VERDICTS.get(exit_code, "suspicious")


def scope(pyproject: Path = ROOT / "pyproject.toml") -> list[str]:
    """The dotted names of the modules ``[tool.mutmut]`` mutates, sorted."""
    cfg = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["mutmut"]
    files: list[str] = []
    for src in cfg["source_paths"]:
        for path in sorted((pyproject.parent / src).rglob("*.py")):
            rel = path.relative_to(pyproject.parent).as_posix()
            if cfg.get("only_mutate") and not any(
                fnmatch.fnmatch(rel, p) for p in cfg["only_mutate"]
            ):
                continue
            if any(fnmatch.fnmatch(rel, p) for p in cfg.get("do_not_mutate", [])):
                continue
            if path.name == "__init__.py":
                continue
            files.append(rel[: -len(".py")].replace("/", "."))
    return sorted(files)


def module_of(mutant: str) -> str:
    """``biglide.kinematics`` for ``biglide.kinematics.x_fk__mutmut_3``."""
    return mutant.rsplit(".", 1)[0]


def summarise(verdicts: dict[str, str]) -> dict[str, Any]:
    """Counts per verdict, the number of mutants and the score (None when none was tried)."""
    counts: dict[str, int] = {}
    for v in verdicts.values():
        counts[v] = counts.get(v, 0) + 1
    tried = sum(n for v, n in counts.items() if v != "not checked")
    detected = sum(counts.get(v, 0) for v in DETECTED)
    return {
        "mutants": len(verdicts),
        "tried": tried,
        "counts": dict(sorted(counts.items())),
        "detected": detected,
        "score": round(detected / tried, 4) if tried else None,
        "complete": tried == len(verdicts),
    }


def read_mutants(mutants_dir: Path) -> dict[str, dict[str, Any]]:
    """Per module of the scope with verdicts in ``mutants_dir``: its mutants' verdicts and the
    changed lines of those not detected."""
    out: dict[str, dict[str, Any]] = {}
    for module in scope():
        meta = mutants_dir / (module.replace(".", "/") + ".py.meta")
        if not meta.exists():
            continue
        try:
            codes = json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]
        except (json.JSONDecodeError, KeyError):
            # a run stopped while mutmut wrote this file: the module's recorded results stay
            print(
                f"mutation: {meta.relative_to(mutants_dir.parent)} is unreadable (a stopped "
                f"run?): {module} keeps its recorded results; run the command for it again",
                file=sys.stderr,
            )
            continue
        verdicts = {name: verdict(code) for name, code in sorted(codes.items())}
        if not verdicts or all(v == "not checked" for v in verdicts.values()):
            continue
        out[module] = {"verdicts": verdicts}
    return out


def diff_of(mutant: str) -> str:
    """The changed lines of ``mutant`` (as ``mutmut show`` prints them, less the header)."""
    # imported here: mutmut reads its configuration from the working directory when imported
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    path = Path(module_of(mutant).replace(".", "/") + ".py")
    shown = get_diff_for_mutant(mutant, path=path)
    lines = [
        line
        for line in shown.splitlines()
        if line[:1] in "+-" and not line.startswith(("+++", "---"))
    ]
    return "\n".join(lines)


def merge(old: dict[str, Any], fresh: dict[str, dict[str, Any]], stamp: str) -> dict[str, Any]:
    """``old`` results with the modules of ``fresh`` replaced; the survivors of the replaced
    modules replaced too, those of the others kept."""
    modules = dict(old.get("modules", {}))
    survivors = {k: v for k, v in old.get("survivors", {}).items() if module_of(k) not in fresh}
    for module, data in fresh.items():
        entry = summarise(data["verdicts"])
        entry["run"] = stamp
        modules[module] = entry
        if not entry["complete"]:
            continue  # a partial run's survivors are not yet examined (see the module doc)
        for name, v in data["verdicts"].items():
            if v not in DETECTED and v != "not checked":
                survivors[name] = {"verdict": v, "diff": data.get("diffs", {}).get(name, "")}
    every: dict[str, str] = {}
    for module, entry in modules.items():
        if not entry["complete"]:
            continue
        for v, n in entry["counts"].items():
            for i in range(n):
                every[f"{module}.{v}.{i}"] = v
    total = summarise(every)
    return {
        "tool": old.get("tool", ""),
        "tests": "the fast tier (pytest -m fast), less the tests that read the source as text",
        "all": {k: total[k] for k in ("mutants", "tried", "counts", "detected", "score")},
        "modules": dict(sorted(modules.items())),
        "not_run": [m for m in scope() if m not in modules],
        "survivors": dict(sorted(survivors.items())),
    }


def reasons(path: Path = REASONS) -> dict[str, str]:
    """Mutant name -> why it survives, from ``docs/mutation-survivors.toml``."""
    if not path.exists():
        return {}
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    return {name: entry["reason"] for name, entry in data.items()}


def _pct(score: float | None) -> str:
    return "-" if score is None else f"{100 * score:.1f} %"


def render(results: dict[str, Any], why: dict[str, str]) -> str:
    """The generated part of docs/mutation.md, between its markers."""
    rows = [
        BEGIN,
        "",
        f"Tool: {results['tool']}; tests: {results['tests']}.",
        "",
        "| module | mutants | tried | killed | timeout | survived | no tests | score | run |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for module, e in results["modules"].items():
        c = e["counts"]
        rows.append(
            f"| `{module}` | {e['mutants']} | {e['tried']} | {c.get('killed', 0)} | "
            f"{c.get('timeout', 0)} | {c.get('survived', 0)} | {c.get('no tests', 0)} | "
            f"{_pct(e['score'])} | {e['run']}"
            f"{'' if e['complete'] else ' (partial: not in the total)'} |"
        )
    a = results["all"]
    c = a["counts"]
    rows.append(
        f"| **all** | {a['mutants']} | {a['tried']} | {c.get('killed', 0)} | "
        f"{c.get('timeout', 0)} | {c.get('survived', 0)} | {c.get('no tests', 0)} | "
        f"**{_pct(a['score'])}** | |"
    )
    rows += [
        "",
        "Modules in the scope not yet run: "
        + (", ".join(f"`{m}`" for m in results["not_run"]) or "none")
        + ".",
        "",
    ]
    rows += ["### Survivors", ""]
    if results["survivors"]:
        rows += ["| mutant | verdict | change | why it survives |", "|---|---|---|---|"]
        for name, s in results["survivors"].items():
            change = "<br>".join(
                f"`{line.replace('|', chr(92) + '|')}`" for line in s["diff"].splitlines()
            )
            reason = why.get(name, "**no reason recorded**").replace("|", "\\|")
            rows.append(f"| `{name}` | {s['verdict']} | {change} | {reason} |")
    else:
        rows.append("None.")
    rows += ["", END]
    return "\n".join(rows)


def write_page(results: dict[str, Any], page: Path = PAGE) -> None:
    """Replace the generated part of ``page`` with :func:`render` of ``results``."""
    text = page.read_text(encoding="utf-8")
    head, _, rest = text.partition(BEGIN)
    _, _, tail = rest.partition(END)
    page.write_text(head + render(results, reasons()) + tail, encoding="utf-8")


def _tool_version() -> str:
    from importlib.metadata import version

    return f"mutmut {version('mutmut')}"


def main(argv: list[str] | None = None) -> int:
    """Merge the verdicts in mutants/ into the results file and rewrite the page."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check-module", help="exit 2 unless this module is in the scope")
    args = parser.parse_args(argv)
    if args.check_module is not None:
        if args.check_module not in scope():
            print(
                f"scripts/mutation.sh: module '{args.check_module}' is not mutated here; "
                f"the modules in [tool.mutmut]'s scope are: {', '.join(scope())}",
                file=sys.stderr,
            )
            return 2
        return 0
    os.chdir(ROOT)  # mutmut's configuration (pyproject.toml) is read from here
    fresh = read_mutants(ROOT / "mutants")
    for data in fresh.values():
        data["diffs"] = {
            name: diff_of(name)
            for name, v in data["verdicts"].items()
            if v not in DETECTED and v != "not checked"
        }
    old = json.loads(RESULTS.read_text(encoding="utf-8")) if RESULTS.exists() else {}
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d")
    results = merge(old, fresh, stamp)
    results["tool"] = _tool_version()
    RESULTS.write_text(json.dumps(results, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    write_page(results)
    missing = [n for n in results["survivors"] if n not in reasons()]
    a = results["all"]
    print(
        f"mutation: {a['detected']} of {a['tried']} mutants tried detected "
        f"({_pct(a['score'])}); {len(results['survivors'])} survivors, "
        f"{len(missing)} without a reason in {REASONS.relative_to(ROOT)}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
