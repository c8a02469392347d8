"""The structural checks of a scenario, made without opening any FMU: times, steps, names, hooks.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

from .model import Scenario, is_multiple, split_name
from .schema import ALGORITHMS, ALL_OUTPUTS, Checker, fmt as _fmt, suggest as _suggest


def check(s: Scenario) -> None:
    """Check times, steps, names and the order (everything that needs no modelDescription)."""
    c = Checker(s.source)
    base_ok = _check_times(c, s)
    _check_steps(c, s, base_ok)
    _check_names(c, s)
    _check_hooks(c, s)
    c.raise_if_any()


def _check_times(c: Checker, s: Scenario) -> bool:
    """Base step, algorithm, start/stop, tolerance, record interval; whether the base step
    is usable for the checks that divide by it."""
    base_ok = s.base_step > 0
    if not base_ok:
        c.add("simulation.base_step", f"{_fmt(s.base_step)}: must be a positive number of seconds")
    if s.algorithm not in ALGORITHMS:
        c.add(
            "simulation.algorithm",
            f"{_fmt(s.algorithm)} is not allowed"
            f"{_suggest(s.algorithm, ALGORITHMS)} (allowed: "
            f"{', '.join(ALGORITHMS)})",
        )
    if not s.stop_time > s.start_time:
        c.add(
            "simulation.stop_time",
            f"{_fmt(s.stop_time)}: must be greater than start_time ({_fmt(s.start_time)})",
        )
    elif base_ok and not is_multiple(s.stop_time - s.start_time, s.base_step):
        c.add(
            "simulation.stop_time",
            f"the duration stop_time - start_time = {_fmt(s.stop_time - s.start_time)} "
            f"is not an integer multiple of base_step = {_fmt(s.base_step)}",
        )
    if s.tolerance is not None and not s.tolerance > 0:
        c.add("simulation.tolerance", f"{_fmt(s.tolerance)}: must be positive")
    if s.record_interval is not None:
        if not s.record_interval > 0:
            c.add(
                "simulation.record_interval",
                f"{_fmt(s.record_interval)}: must be a positive number of seconds",
            )
        elif base_ok and not is_multiple(s.record_interval, s.base_step):
            c.add(
                "simulation.record_interval",
                f"{_fmt(s.record_interval)} is not an integer multiple of base_step = "
                f"{_fmt(s.base_step)}",
            )
    return base_ok


def _check_steps(c: Checker, s: Scenario, base_ok: bool) -> None:
    """Each instance's step: positive, a multiple of the base step."""
    for name, f in s.fmus.items():
        if f.step is None:
            continue
        if not f.step > 0:
            c.add(f"fmus.{name}.step", f"{_fmt(f.step)}: must be a positive number of seconds")
        elif base_ok and not is_multiple(f.step, s.base_step):
            c.add(
                f"fmus.{name}.step",
                f"{_fmt(f.step)} is not an integer multiple of base_step = "
                f"{_fmt(s.base_step)} (ratio {f.step / s.base_step:.6g})",
            )


def _check_names(c: Checker, s: Scenario) -> None:
    """The instances named by the order, the connections, the record list and the options
    exist; an input takes one connection."""
    names = list(s.fmus)
    if s.order:
        seen = set()
        for i, inst in enumerate(s.order):
            if inst not in s.fmus:
                c.add(
                    f"simulation.order[{i}]",
                    f"unknown instance {inst!r}"
                    f"{_suggest(inst, names)} (instances: "
                    f"{', '.join(names)})",
                )
            elif inst in seen:
                c.add(f"simulation.order[{i}]", f"instance {inst!r} appears twice")
            seen.add(inst)
        missing = [n for n in names if n not in seen]
        if missing:
            c.add(
                "simulation.order", f"must list every instance once; missing: {', '.join(missing)}"
            )
    targets: dict[str, int] = {}
    for i, conn in enumerate(s.connections):
        for end, inst in (("from", conn.source), ("to", conn.target)):
            if inst not in s.fmus:
                c.add(
                    f"connections[{i}].{end}",
                    f"unknown instance {inst!r} in "
                    f"{_fmt(conn.source_name if end == 'from' else conn.target_name)}"
                    f"{_suggest(inst, names)} (instances: {', '.join(names)})",
                )
        if conn.target_name in targets:
            c.add(
                f"connections[{i}].to",
                f"{conn.target_name!r} is already connected "
                f"(connections[{targets[conn.target_name]}]); an "
                f"input takes one connection",
            )
        targets.setdefault(conn.target_name, i)
    for i, rname in enumerate(s.record):
        if rname == ALL_OUTPUTS:
            continue
        try:
            inst, _ = split_name(rname)
        except ValueError:
            c.add(
                f"record.variables[{i}]",
                f"{_fmt(rname)} is not of the form 'instance.variable' (or 'instance.*')",
            )
            continue
        if inst not in s.fmus:
            c.add(
                f"record.variables[{i}]",
                f"unknown instance {inst!r} in {_fmt(rname)}{_suggest(inst, names)}",
            )
    for oname, opt in s.options.items():
        for i, inst in enumerate(opt.step):
            if inst not in s.fmus:
                c.add(
                    f"options.{oname}.step[{i}]",
                    f"unknown instance {inst!r}{_suggest(inst, names)}",
                )
        for i, vname in enumerate(opt.set):
            try:
                inst, _ = split_name(vname)
            except ValueError:
                c.add(
                    f"options.{oname}.set[{i}]",
                    f"{_fmt(vname)} is not of the form 'instance.variable'",
                )
                continue
            if inst not in s.fmus:
                c.add(
                    f"options.{oname}.set[{i}]", f"unknown instance {inst!r}{_suggest(inst, names)}"
                )


def _check_hooks(c: Checker, s: Scenario) -> None:
    """Every hook is a ``module:function`` string (whether it imports: :func:`load_hook`)."""
    for field_name, hooks in (
        ("simulation.stop_condition", [s.stop_condition] if s.stop_condition else []),
        ("postprocess.hooks", s.postprocess),
        ("postprocess.plots", s.plots),
        ("build.hook", [s.build_hook] if s.build_hook else []),
    ):
        for h in hooks:
            if ":" not in h or not h.partition(":")[0] or not h.rpartition(":")[2]:
                c.add(field_name, f"{_fmt(h)} is not of the form 'module:function'")
