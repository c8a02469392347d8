"""The command-line reference, ``docs/reference/cli.md``, generated from the argument parsers.

``python -m cosim.app.cli_doc`` rewrites the page's generated region from the parsers the
``cosim`` command builds (:func:`cosim.app.cli.build_parser`) and those of the plug-in commands,
which parse their own arguments (:data:`PLUGIN_PARSERS`); ``--check`` only compares and exits 1
when the page and the parsers differ (``tests/test_reference_docs.py`` runs the same
comparison). Every command gets its description, and every option its flags, metavar, default,
choices and help text, so that an option added to a parser is in the reference after one
command, and a reference that was not regenerated fails a test.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from .exit_status import EXIT_FAILED, EXIT_OK

__all__ = ["PLUGIN_PARSERS", "COMMAND", "command_parsers", "render", "page", "write", "main"]

COMMAND = "python -m cosim.app.cli_doc"
"""the command that regenerates the page (named in the page and in the test's message)"""

PLUGIN_PARSERS: dict[str, tuple[str, ...]] = {
    # command -> "module:function" of each parser it uses (`cosim design` parses `pdc` and
    # `ctc` with two parsers of their own); a plug-in command missing here is an error of
    # render(), so that a new command cannot be left out of the reference
    "sweep": ("cosim.app.sweep:build_parser",),
    "export-ssp": ("cosim.app.export_ssp:build_parser",),
    "table1": ("cosim.app.table1:_parser",),
    "design": ("biglide.pdc_design:_parser", "biglide.pdc_design:_ctc_parser"),
}
"""the parsers of the plug-in commands (:data:`cosim.app.cli.PLUGIN_COMMANDS`)"""

BEGIN = f"<!-- generated: cli-reference ({COMMAND}) -->"
END = "<!-- end generated: cli-reference -->"
DOC = Path(__file__).resolve().parents[2] / "docs" / "reference" / "cli.md"


def _factory(target: str) -> Callable[[], argparse.ArgumentParser]:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def command_parsers() -> list[tuple[str, str, argparse.ArgumentParser]]:
    """Every command of ``cosim`` with its parser, in the order of ``cosim --help``.

    Returns
    -------
    list of tuple
        ``(name, help, parser)``: ``name`` as typed after ``cosim`` (``design pdc``), ``help``
        the one-line summary of ``cosim --help``.

    Raises
    ------
    KeyError
        A plug-in command with no entry in :data:`PLUGIN_PARSERS`.
    """
    from .cli import PLUGIN_COMMANDS, build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help or "" for a in sub._choices_actions}
    found: list[tuple[str, str, argparse.ArgumentParser]] = []
    for name, p in sub.choices.items():
        if name not in PLUGIN_COMMANDS:
            found.append((name, helps.get(name, ""), p))
            continue
        if name not in PLUGIN_PARSERS:
            raise KeyError(
                f"the command {name!r} has no parser in cosim.app.cli_doc.PLUGIN_PARSERS: "
                f"add the function that builds its parser there"
            )
        for target in PLUGIN_PARSERS[name]:
            plugin = _factory(target)()
            # `cosim design pdc`: the prog names the sub-command
            words = plugin.prog.split()[1:] if plugin.prog.startswith("cosim ") else [name]
            found.append((" ".join(words), PLUGIN_COMMANDS[name][1], plugin))
    return found


_ROOT = str(Path(__file__).resolve().parents[2]) + "/"


def _cell(text: str) -> str:
    # a help text may name a file of the checkout by its absolute path (computed at import):
    # the page names it from the repository's root, the same on every machine
    text = str(text).replace(_ROOT, "")
    return " ".join(text.split()).replace("|", "\\|")


def _default(action: argparse.Action) -> str:
    if action.required:
        return "required"
    if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
        return "off" if action.default is False else "on"
    value = action.default
    if value is None or value == argparse.SUPPRESS or value == []:
        return ""
    return _cell(f"`{value}`")


def _flags(action: argparse.Action) -> str:
    if not action.option_strings:
        return _cell(f"`{action.metavar or action.dest}`")
    value = ""
    if action.nargs != 0:
        metavar = action.metavar or (action.dest.upper() if not action.choices else "")
        value = f" {metavar}" if metavar else ""
        if action.nargs == "?":
            value = f" [{metavar}]"
    return _cell(", ".join(f"`{flag}{value}`" for flag in action.option_strings))


def _rows(actions: Sequence[argparse.Action]) -> list[str]:
    lines = ["| argument | default | choices | meaning |", "|---|---|---|---|"]
    for a in actions:
        choices = _cell(", ".join(f"`{c}`" for c in a.choices)) if a.choices else ""
        help_text = "" if a.help == argparse.SUPPRESS else a.help or ""
        if isinstance(a, argparse._AppendAction) and "repeat" not in help_text:
            help_text += " (repeatable)"
        lines.append(f"| {_flags(a)} | {_default(a)} | {choices} | {_cell(help_text)} |")
    return lines


def _section(name: str, summary: str, parser: argparse.ArgumentParser) -> list[str]:
    lines = [f"## `cosim {name}`", "", _cell(parser.description or summary), ""]
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    positional = [a for a in actions if not a.option_strings]
    options = [a for a in actions if a.option_strings]
    if positional:
        lines += _rows(positional) + [""]
    if options:
        lines += _rows(options) + [""]
    if not actions:
        lines += ["No arguments.", ""]
    return lines


def render() -> str:
    """The generated region of the page (between its two marker lines, which are included).

    Returns
    -------
    str
        The Markdown text, ending in a newline.
    """
    from .cli import build_parser

    top = build_parser()
    commands = command_parsers()
    lines = [BEGIN, "", _cell(top.description or ""), ""]
    lines += ["| command | what it does |", "|---|---|"]
    lines += [
        f"| [`cosim {n}`](#cosim-{n.replace(' ', '-')}) | {_cell(h)} |" for n, h, _ in commands
    ]
    lines.append("")
    for name, summary, parser in commands:
        lines += _section(name, summary, parser)
    lines.append(END)
    return "\n".join(lines) + "\n"


def page(text: str) -> str:
    """``text`` (the page as it is) with its generated region replaced by :func:`render`.

    Parameters
    ----------
    text : str
        The page's current text: it must hold the two marker lines, once each.

    Returns
    -------
    str
        The page with the region regenerated (the text around it kept).

    Raises
    ------
    ValueError
        The markers are missing, repeated or out of order.
    """
    first, last = text.find(BEGIN), text.find(END)
    if text.count(BEGIN) != 1 or text.count(END) != 1 or last < first:
        raise ValueError(f"the page needs the lines {BEGIN!r} and {END!r}, once each, in order")
    return text[:first] + render() + text[last + len(END) + 1 :]


def write(doc: Path = DOC, check: bool = False) -> int:
    """Regenerate ``doc`` (or, with ``check``, only compare it).

    Parameters
    ----------
    doc : pathlib.Path
        The page (default ``docs/reference/cli.md`` of this checkout).
    check : bool
        Compare only: print the difference and return 1 when the page is not a regeneration.

    Returns
    -------
    int
        The exit status: 0 up to date (or written), 1 differs (``check``).
    """
    text = doc.read_text(encoding="utf-8")
    new = page(text)
    if new == text:
        return EXIT_OK
    if check:
        diff = difflib.unified_diff(text.splitlines(), new.splitlines(), str(doc), "regenerated")
        print("\n".join(diff))
        print(f"{doc} differs from the parsers: run `{COMMAND}`", file=sys.stderr)
        return EXIT_FAILED
    doc.write_text(new, encoding="utf-8")
    print(f"wrote {doc}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cosim.app.cli_doc [--doc FILE] [--check]``.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (:func:`write`).
    """
    p = argparse.ArgumentParser(
        prog=COMMAND, description="Regenerate the command-line reference from the parsers."
    )
    p.add_argument("--doc", type=Path, default=DOC, help="the page (default docs/reference/cli.md)")
    p.add_argument("--check", action="store_true", help="compare only; exit 1 when it differs")
    args = p.parse_args(argv)
    return write(args.doc, args.check)


if __name__ == "__main__":
    sys.exit(main())
