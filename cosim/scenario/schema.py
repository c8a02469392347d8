"""The vocabulary of scenario files and how a bad one is reported.

What a scenario file (TOML, or SSP read into the same shape) may say: its tables and keys, the
algorithms, the special record entry ``"all outputs"``; :class:`ScenarioError`, raised for
any bad input; and :class:`Checker`, which collects the problems of one file so that one error
lists all of them, each naming the field, the value and what is allowed. Shared by
:mod:`cosim.scenario`, :mod:`cosim.ssp.read` and :mod:`cosim.sweep.study`; it imports none of them.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

ALGORITHMS = ("gauss-seidel", "jacobi")
ALL_OUTPUTS = "all outputs"
STEP_RTOL = 1e-9
"""Relative tolerance when checking that a step is an integer multiple of the base step."""

#: An instance name: no dots (``instance.variable`` splits at the first one).
INSTANCE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: The keys of each table of a scenario file.
TOP_KEYS = (
    "description",
    "simulation",
    "fmus",
    "connections",
    "record",
    "postprocess",
    "options",
    "build",
    "coupling",
)
SIM_KEYS = (
    "start_time",
    "stop_time",
    "duration",
    "base_step",
    "algorithm",
    "order",
    "record_interval",
    "tolerance",
    "stop_condition",
)
FMU_KEYS = ("path", "step", "parameters", "inputs", "parameter_sets")
CONN_KEYS = ("from", "to")
RECORD_KEYS = ("variables",)
POST_KEYS = ("hooks", "plots")
OPTION_KEYS = ("help", "set", "step", "simulation", "variants", "default")
#: ``[simulation]`` fields an option may set (``[options.NAME] simulation = [...]``).
OPTION_SIMULATION_FIELDS = ("base_step", "record_interval", "tolerance", "stop_time", "duration")
BUILD_KEYS = ("hook", "output_dir", "output_dir_fmi3")
#: The types a parameter or input value may have in a file.
VALUE_TYPES = (bool, int, float, str)


class ScenarioError(ValueError):
    """A scenario (or an override of it) is invalid. The CLI maps it to exit status 2."""


# --------------------------------------------------------------------------------------
# checking helpers


def suggest(word: str, choices) -> str:
    match = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{match[0]}'?" if match else ""


def repeated(items) -> list:
    """The items that occur more than once in ``items``, sorted (for a "given twice"
    refusal: a second one would replace the first, or be dropped, without a word)."""
    seen: set = set()
    twice: set = set()
    for x in items:
        (twice if x in seen else seen).add(x)
    return sorted(twice)


def fmt(value: Any) -> str:
    """A value as a message shows it: numbers plainly (0.0338, not np.float64(0.0338))."""
    if hasattr(value, "item") and hasattr(value, "dtype") and getattr(value, "ndim", 1) == 0:
        value = value.item()  # a numpy scalar
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def type_name(value: Any) -> str:
    return {
        bool: "boolean",
        int: "integer",
        float: "float",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(value), type(value).__name__)


class Checker:
    """Collects problems so that one error lists all of them (also the study files' checker)."""

    #: what ``raise_if_any`` raises, and the word its message uses for the file
    error: type[Exception] = ScenarioError
    kind = "scenario"

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def add(self, where: str, message: str) -> None:
        self.problems.append(f"{where}: {message}" if where else message)

    def keys(self, table: dict, where: str, allowed: tuple[str, ...]) -> None:
        for key in table:
            if key not in allowed:
                label = f"[{where}]" if where else "the top level"
                self.add(
                    f"{where}.{key}" if where else key,
                    f"unknown key '{key}' in {label}{suggest(key, allowed)}"
                    f" (allowed: {', '.join(allowed)})",
                )

    def get(
        self,
        table: dict,
        key: str,
        where: str,
        types: tuple[type, ...],
        what: str,
        default: Any = None,
        required: bool = False,
    ) -> Any:
        name = f"{where}.{key}" if where else key
        if key not in table:
            if required:
                self.add(name, f"missing; expected {what}")
            return default
        value = table[key]
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if not ok:
            self.add(name, f"{fmt(value)} is a {type_name(value)}; expected {what}")
            return default
        if float in types and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, float) and not math.isfinite(value):
            self.add(name, f"{fmt(value)} is not finite; expected {what}")
            return default
        return value

    def str_list(self, table: dict, key: str, where: str, what: str) -> list[str]:
        value = self.get(table, key, where, (list,), what, default=[])
        out = []
        for i, item in enumerate(value):
            if not isinstance(item, str):
                self.add(
                    f"{where}.{key}[{i}]", f"{fmt(item)} is a {type_name(item)}; expected a string"
                )
            else:
                out.append(item)
        return out

    def raise_if_any(self) -> None:
        if self.problems:
            head = f"invalid {self.kind} {self.source}:"
            if len(self.problems) == 1:  # one problem, one line
                raise self.error(f"{head} {self.problems[0]}")
            raise self.error(head + "\n  " + "\n  ".join(self.problems))
