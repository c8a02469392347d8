"""The benchmarks' records and the Markdown that docs/performance.md shows from them.

A benchmark run with ``--record`` (or ``--markdown FILE``) writes one JSON file per benchmark
under ``benchmarks/results/``, named ``<benchmark>-<UTC time stamp>.json``: the benchmark, the
UTC time, the commit, the machine, the command, whether it was a ``--quick`` run, its figures
and notes. The page's two generated regions (``benchmark-targets`` and ``benchmark-figures``)
are rendered from the newest record of each benchmark, so that no figure is typed by hand:
``benchmarks/run.py --render docs/performance.md`` rewrites them, and a test compares the page
with a rendering of the records it names.

The targets are declared here, once: each names its benchmark, the figure (by its label in
the benchmark's output), the comparison and the bound. Past measurements, from before the
records existed, are in ``benchmarks/results/history.json``.
"""

from __future__ import annotations

import json
import re
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: the command that rewrites the generated regions of a page from the records
RENDER = ".venv/bin/python benchmarks/run.py --render docs/performance.md"
REGIONS = ("benchmark-targets", "benchmark-figures")
_RECORD = re.compile(r"^(?P<name>[a-z0-9_]+)-(?P<stamp>\d{8}T\d{6}Z)\.json$")
RECORD_REF = re.compile(r"`(benchmarks/results/[a-z0-9_]+-\d{8}T\d{6}Z\.json)`")


@dataclass(frozen=True)
class Target:
    """A target: ``figure`` of benchmark ``bench`` compared with ``bound`` by ``op``."""

    text: str
    bench: str
    figure: str
    op: str
    bound: float
    unit: str = ""


#: The project's targets (the issues that set them), the figure of each, its bound.
TARGETS: tuple[Target, ...] = (
    Target(
        "plant FMU through raw FMI calls / the model in-process",
        "plant_fmu_step",
        "overhead ratio FMU (raw ctypes) / in-process",
        "<=",
        1.10,
    ),
    Target(
        "PDC design, cvxpy compilation included",
        "pdc_design",
        "first LMI design, omega 50 (cvxpy compile + Clarabel)",
        "<",
        1.0,
        "s",
    ),
    Target(
        "stepping loop, real-time factor at eps = 1 ms (paper, PDC)",
        "cosim_paper",
        "PDC: real-time factor, stepping loop",
        ">=",
        50.0,
    ),
    Target(
        "`master.run` with FMU load and initialisation, real-time factor at 1 ms (PDC)",
        "cosim_paper",
        "PDC: real-time factor, whole run",
        ">=",
        20.0,
    ),
    Target(
        "co-simulation / the same models in one Python loop (PDC)",
        "cosim_paper",
        "PDC: overhead co-simulation / in-process, loop",
        "<=",
        1.10,
    ),
    Target(
        "co-simulation / the same models compiled in one loop (PDC)",
        "limit",
        "PDC: co-simulation / limit",
        "<=",
        10.0,
    ),
    Target(
        "iterated algebraic loops / the delay, whole run",
        "coupling",
        "ratio iterate / delay, whole run",
        "<=",
        1.5,
    ),
    Target(
        "0.5 s of the paper's scenario at 0.1 ms, whole run (real-time factor >= 5)",
        "stream",
        "kept: run",
        "<=",
        0.1,
        "s",
    ),
    Target("writing results, streamed / kept run", "stream", "streamed / kept run", "<=", 1.05),
    Target(
        "peak memory of `cosim run --stream --no-plots`, long run - 2 s run",
        "stream_memory",
        "no plots: difference",
        "<=",
        30.0,
        "MB",
    ),
    Target(
        "whole `cosim run` with plots / `--no-plots`",
        "cli",
        "**with plots / --no-plots**",
        "<=",
        1.5,
    ),
    Target(
        "fixed cost: 1-step `cosim run --no-plots` / `import numpy`",
        "cli",
        "**fixed cost: one-step run / import numpy**",
        "<=",
        5.0,
    ),
    Target(
        "sweep of the plant FMU, 2 workers vs 1, efficiency",
        "sweep",
        "parallel efficiency, 2 workers vs 1: T1 / (2 T2)",
        ">=",
        0.85,
    ),
    Target(
        "`studies/smoke.toml`, whole `cosim sweep`, 2 workers / 1 worker",
        "sweep_cli",
        "**forkserver: smoke, 2 workers / 1 worker**",
        "<=",
        0.7,
    ),
    Target(
        "12 runs of 1 s at 0.1 ms, whole `cosim sweep`, 2-worker efficiency",
        "sweep_cli",
        "**forkserver: 12 x 1 s, 2-worker efficiency T1 / (2 T2)**",
        ">=",
        0.9,
    ),
    Target(
        "one-step runs through Dask, 2 workers (2000 runs; 400 quick)",
        "sweep_scale",
        "one-step runs, 2 workers, batched tasks (default)",
        ">=",
        100.0,
        "runs/s",
    ),
    Target(
        "our master / libcosim, the same FMUs and steps (Jacobi)",
        "importers",
        "ratio cosim (jacobi) / libcosim",
        "<=",
        1.0,
    ),
)

#: benchmark -> the figures the page shows (all the others are in its record); a benchmark
#: not listed here has its first :data:`FIRST` figures shown
SHOWN: dict[str, tuple[str, ...]] = {
    "plant_fmu_step": (
        "one 1 ms step, in-process model (step + 16 outputs)",
        "one 1 ms step, FMU via raw ctypes (fmi2SetReal/DoStep/GetReal)",
        "one 1 ms step, FMU via fmpy FMU2Slave",
        "overhead ratio FMU (raw ctypes) / in-process",
        "ratio FMI 3.0 / FMI 2.0 raw step",
    ),
    "pdc_design": (
        "import cvxpy (fresh process)",
        "premise bounds (grid 25x25x5 + L-BFGS-B; cached per process)",
        "first LMI design, omega 50 (cvxpy compile + Clarabel)",
    ),
    "controller_step": (
        "one step, CTC (compute + commit)",
        "one step, PDC tracking (compute + commit)",
        "one step, CTC FMU (fmpy) (setReal inputs, getReal outputs, doStep)",
        "one step, PDC FMU (fmpy) (setReal inputs, getReal outputs, doStep)",
    ),
    "cosim_paper": (
        "PDC: real-time factor, stepping loop",
        "PDC: real-time factor, whole run",
        "CTC: real-time factor, stepping loop",
        "CTC: real-time factor, whole run",
        "PDC: overhead co-simulation / in-process, loop",
        "PDC: max |x_cosim - x_inprocess|",
    ),
    "limit": (
        "PDC: compiled models in one compiled loop (the limit), per step",
        "PDC: co-simulation / limit",
        "CTC: co-simulation / limit",
    ),
    "coupling": (
        "ratio iterate / delay, whole run",
        "ratio iterate / delay, stepping loop",
        "loop evaluations per communication point, mean",
    ),
    "stream": (
        "kept: run",
        "streamed / kept run",
        "CPU of the run's process: streamed CSV / kept",
        "CPU of the CSV writer process",
        "same bytes",
    ),
    "cli": (
        "cosim run --eps 1e-3 --no-plots",
        "**with plots / --no-plots**",
        "**fixed cost: one-step run / import numpy**",
    ),
    "floors": (
        "plots / no plots, measured",
        "**plots / no plots, floor** (target <= 1.5)",
        "**smoke, 2 / 1 workers, floor** (target <= 0.7)",
        "**12 x 1 s, 2-worker efficiency, ceiling with Dask and pandas** (target >= 0.9)",
    ),
    "sweep": (
        "parallel efficiency, 2 workers vs 1: T1 / (2 T2)",
        "machine ceiling: CPU-bound loop alone / two at once (separate processes)",
    ),
    "sweep_scale": (
        "one-step runs timed",
        "one-step runs, 2 workers, batched tasks (default)",
    ),
    "sweep_cli": (
        "**forkserver: smoke, 2 workers / 1 worker**",
        "**forkserver: 12 x 1 s, 2-worker efficiency T1 / (2 T2)**",
        "**forkserver: 12 x 4 s, 2-worker efficiency T1 / (2 T2)**",
    ),
    "dynamics": (
        "joint_accelerations, per call",
        "internal_forces (closed form), per call",
        "internal_forces_eq17 (P, L, Q, W term by term), per call",
        "inverse_dynamics, per call",
    ),
    "master_loop": (
        "master loop, Gauss-Seidel, per base step",
        "the same FMI calls raw in a bare loop, per base step",
    ),
    "importers": (
        "ratio cosim (jacobi) / libcosim",
        "ratio cosim (gauss-seidel) / libcosim",
        "max |libcosim - cosim (jacobi)| / max(1, |value|)",
    ),
    "instructions": (
        "PDC: default build (compiled models), instructions per 1 ms step",
        "CTC: default build (compiled models), instructions per 1 ms step",
        "PDC: compile=off (pure Python) / default build",
    ),
    "trees": (
        "PDC eps=0.001: base / this checkout, per step",
        "CTC eps=0.001: base / this checkout, per step",
        "PDC eps=0.0001: base / this checkout, per step",
    ),
    "trees_instructions": ("PDC: this checkout / base", "CTC: this checkout / base"),
    "builds": (
        "PDC: compile=off (pure Python) / default build",
        "CTC: compile=off (pure Python) / default build",
    ),
    "stream_memory": (
        "long run's duration",
        "no plots: difference",
        "with figures: difference",
    ),
}

FIRST = 4

_OPS = {
    "<=": lambda v, b: v <= b,
    "<": lambda v, b: v < b,
    ">=": lambda v, b: v >= b,
    ">": lambda v, b: v > b,
}


def commit() -> str | None:
    """The checkout's commit (short hash, ``+`` when the tree has changes), or None."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
    except OSError:
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("+" if dirty.stdout.strip() else "")


def write_record(
    name: str,
    result: dict,
    *,
    quick: bool,
    command: str,
    machine: str,
    load: tuple[float, float] | None = None,
) -> Path:
    """Write one benchmark's result as ``benchmarks/results/<name>-<stamp>.json``.

    Parameters
    ----------
    name : str
        The benchmark's name (a key of ``benchmarks.run.BENCHMARKS``).
    result : dict
        What the benchmark returned (``figures``: label -> (value, unit); ``notes``) and its
        ``wall_s`` [s].
    quick : bool
        Whether it ran with ``--quick`` (fewer repetitions).
    command : str
        The command line that ran it.
    machine : str
        The machine line (processor, cores, Python, system).
    load : tuple of float, optional
        The 1-minute load average before and after the benchmark (what else ran on the
        machine: with 2 cores, above 2 the benchmark shared them).

    Returns
    -------
    pathlib.Path
        The record written.
    """
    now = time.gmtime()
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}-{time.strftime('%Y%m%dT%H%M%SZ', now)}.json"
    record = {
        "benchmark": name,
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", now),
        "commit": commit(),
        "machine": machine,
        "command": command,
        "quick": quick,
        "load": list(load) if load else None,
        "wall_s": result.get("wall_s"),
        "figures": {k: [_plain(v), u] for k, (v, u) in result["figures"].items()},
        "notes": result.get("notes", ""),
    }
    path.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    return path


def _plain(v):
    # numpy scalars and booleans as JSON's own types
    if hasattr(v, "item"):
        v = v.item()
    return v


def latest_records(directory: Path = RESULTS) -> dict[str, Path]:
    """Benchmark -> its newest record in ``directory`` (by the time stamp in the name)."""
    found: dict[str, tuple[str, Path]] = {}
    for p in sorted(Path(directory).glob("*.json")):
        m = _RECORD.match(p.name)
        if m and (m["name"] not in found or m["stamp"] > found[m["name"]][0]):
            found[m["name"]] = (m["stamp"], p)
    return {k: v for k, (_, v) in found.items()}


def _value(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _load(records: dict[str, Path], order: list[str]) -> list[tuple[str, Path, dict]]:
    known = [n for n in order if n in records] + sorted(set(records) - set(order))
    return [(n, records[n], json.loads(records[n].read_text(encoding="utf-8"))) for n in known]


def _rel(path: Path) -> str:
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return path.name


def render_targets(records: dict[str, Path], order: list[str]) -> str:
    """The targets table: each target, its bound, the current figure and whether it is met.

    Parameters
    ----------
    records : dict
        Benchmark name -> its record file.
    order : list of str
        The benchmarks in the order of ``benchmarks/run.py``.

    Returns
    -------
    str
        Markdown lines (no trailing newline).
    """
    data = {n: d for n, _, d in _load(records, order)}
    lines = [
        "| target | benchmark | bound | current | |",
        "|---|---|---:|---:|---|",
    ]
    for t in TARGETS:
        unit = f" {t.unit}" if t.unit else ""
        rec = data.get(t.bench)
        fig = rec["figures"].get(t.figure) if rec else None
        if fig is None or not isinstance(fig[0], (int, float)):
            current, verdict = "not measured", ""
        else:
            current = f"{_value(float(fig[0]))}{unit}"
            verdict = "met" if _OPS[t.op](float(fig[0]), t.bound) else "**not met**"
            said = ["quick"] if rec.get("quick") else []
            if rec.get("load"):
                said.append(f"load {max(rec['load']):.1f}")
            if said:
                current += f" ({', '.join(said)})"
        lines.append(
            f"| {t.text} | `{t.bench}` | {t.op} {t.bound:g}{unit} | {current} | {verdict} |"
        )
    return "\n".join(lines)


def render_figures(records: dict[str, Path], order: list[str]) -> str:
    """One table of every benchmark's figures the page shows, a row per figure; the first row
    of a benchmark names its record, whether it was a quick run and its command when it was
    not the plain one.

    Parameters
    ----------
    records : dict
        Benchmark name -> its record file.
    order : list of str
        The benchmarks in the order of ``benchmarks/run.py``.

    Returns
    -------
    str
        Markdown lines (no trailing newline).
    """
    loaded = _load(records, order)
    machines = sorted({d["machine"] for _, _, d in loaded})
    lines = [f"Machine: {m}." for m in machines]
    lines += [
        "",
        "Each benchmark ran as `.venv/bin/python benchmarks/run.py NAME`, with `--quick` where "
        "the table says quick, unless its command is given; its record holds every figure. "
        "Load: the 1-minute load average before and after it (on 2 cores, above 2 it shared "
        "them with other work).",
        "",
        "| benchmark | figure | value | unit |",
        "|---|---|---:|---|",
    ]
    for name, path, d in loaded:
        head = f"**`{name}`**{' (quick)' if d['quick'] else ''}: `{_rel(path)}`"
        if d.get("load"):
            head += ", load {:.1f} -> {:.1f}".format(*d["load"])
        if not _plain_command(d["command"], order):
            head += f", `{d['command']}`"
        for label in SHOWN.get(name) or tuple(d["figures"])[:FIRST]:
            value, unit = d["figures"][label]
            cell = label.replace("|", "\\|")  # a table cell cannot hold a bare bar
            lines.append(f"| {head} | {cell} | {_value(value)} | {unit} |")
            head = ""
    return "\n".join(lines)


def _plain_command(command: str, names: list[str]) -> bool:
    """Whether ``command`` is ``benchmarks/run.py`` with nothing but benchmark names,
    ``--quick``, ``--record``, ``--markdown FILE`` or ``--json FILE``: nothing a reader
    needs to repeat the measurement beyond the benchmark's name."""
    words = command.split()
    if "benchmarks/run.py" not in words:
        return False
    rest = iter(words[words.index("benchmarks/run.py") + 1 :])
    for w in rest:
        if w in ("--markdown", "--json"):
            next(rest, None)
        elif w not in names and w not in ("--quick", "--record"):
            return False
    return True


def render(records: dict[str, Path], order: list[str]) -> dict[str, str]:
    """Region name -> its text, for :func:`replace_regions`."""
    return {
        "benchmark-targets": render_targets(records, order),
        "benchmark-figures": render_figures(records, order),
    }


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- generated: {name} ({RENDER}) -->", f"<!-- end generated: {name} -->"


def regions(text: str) -> dict[str, str]:
    """Region name -> the text between its markers in ``text`` (regions it lacks are left out)."""
    out = {}
    for name in REGIONS:
        begin, end = _markers(name)
        if begin in text and end in text:
            out[name] = text.split(begin, 1)[1].split(end, 1)[0].strip("\n")
    return out


def replace_regions(text: str, rendered: dict[str, str]) -> str:
    """``text`` with each generated region's content replaced by ``rendered[name]``; a region
    the text lacks is appended at its end."""
    for name, body in rendered.items():
        begin, end = _markers(name)
        block = f"{begin}\n{body}\n{end}"
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            text = head + block + rest.split(end, 1)[1]
        else:
            text = text.rstrip("\n") + "\n\n" + block + "\n"
    return text


def named_records(text: str) -> dict[str, Path]:
    """Benchmark -> record file, as the page's figures region names them."""
    body = regions(text).get("benchmark-figures", "")
    out = {}
    for ref in RECORD_REF.findall(body):
        m = _RECORD.match(Path(ref).name)
        if m:
            out[m["name"]] = ROOT / ref
    return out
