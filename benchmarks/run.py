"""The project's benchmarks: one documented entry point.

    .venv/bin/python benchmarks/run.py                # every benchmark
    .venv/bin/python benchmarks/run.py --list         # their names
    .venv/bin/python benchmarks/run.py plant_fmu_step --quick --json out/bench.json
    .venv/bin/python benchmarks/run.py cosim_paper --markdown docs/performance.md
    .venv/bin/python benchmarks/run.py --render docs/performance.md

Each benchmark is a function ``f(quick: bool) -> dict`` registered in :data:`BENCHMARKS` below
(add yours there: ``"name": "benchmarks.bench_xxx:function"``). It returns
``{"figures": {label: (value, unit)}, "notes": str}``; this script prints them as a markdown
table and optionally as JSON. ``--record`` writes each benchmark's result as a record under
``benchmarks/results/`` (``benchmarks/report.py``); ``--markdown FILE`` does that and then
rewrites FILE's generated regions (the targets and the current figures) from the newest
records; ``--render FILE`` only rewrites them. Ratios are measured side by side in one run,
interleaved: machines are noisy, and no test asserts a timing.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import report  # noqa: E402  (the checkout on the path first)

#: name -> "module:function". Keep one line per benchmark.
BENCHMARKS: dict[str, str] = {
    "plant_fmu_step": "benchmarks.bench_plant_fmu:bench_plant_fmu_step",
    "pdc_design": "benchmarks.bench_controllers:bench_pdc_design",
    "controller_step": "benchmarks.bench_controllers:bench_controller_step",
    "sweep": "benchmarks.bench_sweep:bench_sweep",
    "cosim_paper": "benchmarks.bench_cosim:bench_cosim",
    "importers": "benchmarks.bench_importers:bench_importers",
    "dynamics": "benchmarks.bench_dynamics:bench_dynamics",
    "master_loop": "benchmarks.bench_master:bench_master_loop",
    "coupling": "benchmarks.bench_coupling:bench_coupling",
    "stream": "benchmarks.bench_stream:bench_stream",
    "sweep_scale": "benchmarks.bench_sweep_scale:bench_sweep_scale",
    "cli": "benchmarks.bench_cli:bench_cli",
    "limit": "benchmarks.bench_limit:bench_limit",
    "instructions": "benchmarks.bench_instructions:bench_instructions",
    "builds": "benchmarks.bench_builds:bench_builds",
    "trees": "benchmarks.bench_trees:bench_trees",
    "trees_instructions": "benchmarks.bench_trees:bench_trees_instructions",
    "sweep_cli": "benchmarks.bench_sweep_cli:bench_sweep_cli",
    "floors": "benchmarks.bench_floors:bench_floors",
    "stream_memory": "benchmarks.bench_stream_memory:bench_stream_memory",
}


def _load(target: str):
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


def machine() -> str:
    try:
        import psutil

        freq = psutil.cpu_freq()
        ghz = f", {freq.max / 1000:.1f} GHz" if freq and freq.max else ""
    except Exception:
        ghz = ""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores{ghz}, Python {platform.python_version()}, {platform.system()} {platform.release()}"


def _relative(arg: str) -> str:
    # a file of the checkout by its path in the checkout: a record names no path of a machine
    if os.path.isabs(arg) and Path(arg).resolve().is_relative_to(ROOT):
        return Path(arg).resolve().relative_to(ROOT).as_posix()
    return arg


def render_into(path: Path) -> int:
    """Rewrite the generated regions of ``path`` from the newest record of each benchmark
    (``benchmarks/report.py``); 2 when the file or the records are missing."""
    records = report.latest_records()
    if not path.is_file():
        print(f"--render {path}: no such file", file=sys.stderr)
        return 2
    if not records:
        print(f"--render: no records in {report.RESULTS.relative_to(ROOT)}", file=sys.stderr)
        return 2
    text = path.read_text(encoding="utf-8")
    path.write_text(
        report.replace_regions(text, report.render(records, list(BENCHMARKS))), encoding="utf-8"
    )
    print(f"{path}: generated regions rewritten from {len(records)} records")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument(
        "--record",
        action="store_true",
        help="write each benchmark's result as a record under benchmarks/results/",
    )
    parser.add_argument(
        "--markdown",
        metavar="FILE",
        help="record the results, then rewrite FILE's generated regions from the records",
    )
    parser.add_argument(
        "--render",
        metavar="FILE",
        help="rewrite FILE's generated regions from the newest records; run nothing",
    )
    args = parser.parse_args(argv)
    if args.render:
        return render_into(Path(args.render))
    if args.list:
        for name, target in BENCHMARKS.items():
            print(f"{name:30s} {target}")
        return 0
    unknown = [n for n in args.names if n not in BENCHMARKS]
    if unknown:
        print(
            f"unknown benchmark(s): {', '.join(unknown)}; known: {', '.join(BENCHMARKS)}",
            file=sys.stderr,
        )
        return 2
    if args.markdown and not Path(args.markdown).is_file():
        print(f"--markdown {args.markdown}: no such file", file=sys.stderr)
        return 2
    names = args.names or list(BENCHMARKS)
    results = {}
    command = " ".join(
        [
            ".venv/bin/python",
            "benchmarks/run.py",
            *map(_relative, sys.argv[1:] if argv is None else argv),
        ]
    )
    print(f"# benchmarks ({time.strftime('%Y-%m-%d %H:%M')}; {machine()})\n")
    print(f"command: {command}\n")
    for name in names:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = _load(BENCHMARKS[name])(quick=args.quick)
        res["wall_s"] = time.perf_counter() - t0
        load = (load0, os.getloadavg()[0])
        results[name] = res
        print(f"## {name}\n\n| figure | value | unit |\n|---|---:|---|")
        for label, (value, unit) in res["figures"].items():
            shown = f"{value:.3g}" if isinstance(value, float) else str(value)
            print(f"| {label} | {shown} | {unit} |")
        if res.get("notes"):
            print(f"\n{res['notes']}")
        print(f"\n(wall time {res['wall_s']:.1f} s)\n")
        if args.record or args.markdown:
            path = report.write_record(
                name, res, quick=args.quick, command=command, machine=machine(), load=load
            )
            print(f"record: {path.relative_to(ROOT)}\n")
    if args.markdown:
        render_into(Path(args.markdown))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"machine": machine(), "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    # ends the process without the FMU libraries' destructors when they are loaded (pythonfmu
    # 0.7.0's is a use-after-free at exit: cosim.exit_process)
    from cosim.fmi.files import exit_process

    exit_process(main())
