"""``cosim table1``: the paper's Table 1 (ISV and IAE of TS-PDC and CTC for three payloads).

Six runs of the paper's scenario (``scenarios/paper.toml``), each exactly what

    cosim run --controller {pdc,ctc} --payload {0,0.816,1.632} [--eps S] --output-dir DIR/<run>

does (results.csv, metrics.json, fmu_messages.log and, unless ``--no-plots``, the figures of
:mod:`biglide.plots` in ``DIR/<controller>_<payload>kg/``), then:

* ``table1.json``: ``{"rows": [{"controller", "delta_m", "IAE", "ISV", "status", ...}],
  "paper": {...}, "units": {...}, ...}``; IAE in m*s and ISV in N^2*s (SI, as every metric);
* ``table1.md``: our numbers beside the paper's, with the units stated (the paper gives none;
  see :data:`PAPER_IAE_UNIT_GUESS`);
* ``table1_comparison.png``: trajectories and radial errors of the six runs (unless
  ``--no-plots``).

Every row's scenario is built and checked as ``cosim run`` checks it (:func:`_plan`) before
anything is written: bad options, a payload the plant refuses, a ``--set`` of a misspelled
variable, a payload or controller given twice, or a ``--set`` of what the table sets per row
(``plant.delta_m``: use ``--payloads``) are refused with exit status 2 and nothing created.

A run that diverges (a plant fault, a non-finite value) is a row with its status and the
time it reached, not a failure of the command. Exit status: 0 the table was written (whatever
the runs' statuses), 1 a run could not be made at all or a table file could not be written,
2 bad options.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import time
from pathlib import Path

from biglide.paper import CONTROLLERS, IAE_UNIT_GUESS, ISV_UNIT_GUESS, PAYLOADS, TABLE1

from ..algorithm import signals
from .exit_status import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK
from .robot import REPO, default_scenario

__all__ = ["main", "PAPER", "PAYLOADS", "CONTROLLERS", "PAPER_IAE_UNIT_GUESS", "verdict"]

# Table 1 as printed and our reading of its units: one place, biglide.paper (the run's summary
# line cites it too)
PAPER = TABLE1
PAPER_IAE_UNIT_GUESS = IAE_UNIT_GUESS
PAPER_ISV_UNIT_GUESS = ISV_UNIT_GUESS

#: Verdict thresholds on the maximum radial error, as fractions of the circle's radius.
TRACKS_FRACTION = 0.1
LOSES_FRACTION = 0.5


def verdict(row: dict, radius: float) -> str:
    """A one-word reading of a run: tracks / degraded / loses the path / diverged / error."""
    status = row.get("status")
    if status == "diverged":
        return "diverged"
    if status != "ok":
        return "error"
    e = row.get("max_radial_error")
    if e is None or not math.isfinite(e):
        return "error"
    if e <= TRACKS_FRACTION * radius:
        return "tracks"
    if e <= LOSES_FRACTION * radius:
        return "degraded"
    return "loses the path"


def run_name(controller: str, delta_m: float) -> str:
    return f"{controller}_{delta_m:g}kg"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cosim table1",
        description="Reproduce Table 1 of Allouche et al. 2017: the paper's scenario with the "
        "TS-PDC and the CTC for payloads 0, 0.816 and 1.632 kg (six runs).",
    )
    p.add_argument(
        "--output-dir",
        default="out/table1",
        metavar="DIR",
        help="where to write table1.json, table1.md, the figures and one "
        "directory per run (default: out/table1)",
    )
    p.add_argument(
        "--eps",
        type=float,
        metavar="SECONDS",
        help="epsilon_t: the communication step of every FMU (default: the scenario's, 1e-4 s)",
    )
    p.add_argument("--no-plots", action="store_true", help="no figures (faster)")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="the scenario (default: scenarios/paper.toml; needs the options "
        "controller, payload and eps)",
    )
    p.add_argument(
        "-d",
        "--duration",
        type=float,
        metavar="SECONDS",
        help="shorter runs (default: the paper's T = 0.5 s; for smoke tests)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VAR=VALUE",
        help="passed to every run (repeatable); refused for what the table sets "
        "per row (plant.delta_m: use --payloads)",
    )
    p.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        metavar="LIST",
        help="subset of pdc,ctc, each once (default: both)",
    )
    p.add_argument(
        "--payloads",
        default=",".join(f"{m:g}" for m in PAYLOADS),
        metavar="LIST",
        help="the payloads in kg, each once (default: 0,0.816,1.632)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return p


def _run_argv(scenario: str, controller: str, delta_m: float, out: Path, args) -> list[str]:
    """The ``cosim run`` command line of one row (checked by :func:`_plan`, run by
    :func:`_run_one`)."""
    argv = [
        "run",
        scenario,
        "--controller",
        controller,
        "--payload",
        repr(float(delta_m)),
        "--output-dir",
        str(out),
        "-q",
    ]
    if args.eps is not None:
        argv += ["--eps", repr(float(args.eps))]
    if args.duration is not None:
        argv += ["-d", repr(float(args.duration))]
    if args.no_plots:
        argv.append("--no-plots")
    for a in args.set:
        argv.append(f"--set={a}")  # (a value starting with "-" is not taken for an option)
    return argv


def _run_one(argv: list[str]) -> tuple[int, str]:
    """One ``cosim run`` (in this process); returns (exit status, stderr text)."""
    from cosim.app import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli._main(argv)
    return code, err.getvalue()


def _row(controller: str, delta_m: float, out: Path, code: int, stderr: str, wall: float) -> dict:
    row = {
        "controller": controller,
        "delta_m": float(delta_m),
        "run": out.name,
        "output_dir": str(out),
        "exit_status": code,
        "wall_time_total_s": wall,
    }
    mpath = out / "metrics.json"
    if not mpath.exists():
        row.update(
            {
                "status": "error",
                "IAE": None,
                "ISV": None,
                "message": stderr.strip().splitlines()[-1]
                if stderr.strip()
                else f"cosim run exited with {code} and wrote no metrics",
            }
        )
        return row
    m = json.loads(mpath.read_text())
    for k in (
        "status",
        "IAE",
        "ISV",
        "IAE_tracking",
        "max_radial_error",
        "max_tracking_error",
        "stop_time",
        "wall_time_s",
        "steps",
        "message",
        "failed_instance",
        "postprocess_errors",
    ):
        if k in m:
            row[k] = m[k]
    row.setdefault("IAE", None)
    row.setdefault("ISV", None)
    row["circle"] = m.get("circle")
    return row


def _fmt(v, scale=1.0, digits=4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}g}"


def write_markdown(path: Path, rows: list[dict], meta: dict) -> None:
    u_iae, s_iae = PAPER_IAE_UNIT_GUESS
    lines = [
        "# Table 1 of Allouche et al. (2017), reproduced",
        "",
        f"Written by `{meta['command']}` on {meta['date']} ({meta['total_wall_s']:.1f} s). "
        f"Scenario `{meta['scenario']}`, epsilon_t = {meta['eps']:g} s, T = "
        f"{meta['stop_time']:g} s; one directory per run beside this file.",
        "",
        f"Units: ours are stated; the paper gives none. ISV in N^2*s (both). Our IAE in "
        f"{u_iae} (= 1e-6 m*s), the unit we believe the paper's IAE is in (a guess: in mm*s its "
        f"CTC at 0 kg, 28.06, would be a mean radial error of 56 mm, more than the workspace; "
        f"see docs/reproduction.md). IAE = integral of |radial error|, ISV = integral of "
        f"Gamma1^2 + Gamma2^2 (the commanded forces).",
        "",
        f"| controller | delta_m [kg] | ISV ours [N^2 s] | ISV paper | IAE ours [{u_iae}] | "
        f"IAE paper [{u_iae}?] | IAE ours / paper | max radial error [mm] | status | verdict |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        i = PAYLOADS.index(r["delta_m"]) if r["delta_m"] in PAYLOADS else None
        p_isv = PAPER["ISV"][r["controller"]][i] if i is not None else None
        p_iae = PAPER["IAE"][r["controller"]][i] if i is not None else None
        ours = None if r.get("IAE") is None else r["IAE"] / s_iae
        ratio = None if ours is None or p_iae is None else ours / p_iae
        status = r.get("status", "?")
        if status != "ok" and r.get("stop_time") is not None:
            status += f" at t = {r['stop_time']:.4g} s"
        label = {"pdc": "TS-PDC", "ctc": "CTC"}[r["controller"]]
        lines.append(
            f"| {label} | {r['delta_m']:g} | {_fmt(r.get('ISV'))} | {_fmt(p_isv)} | "
            f"{_fmt(ours)} | {_fmt(p_iae)} | {_fmt(ratio, digits=3)} | "
            f"{_fmt(r.get('max_radial_error'), 1e3, 3)} | {status} | {r.get('verdict', '')} |"
        )
    lines += [
        "",
        f"Verdict: `tracks` max radial error <= {TRACKS_FRACTION:g} R, `degraded` <= "
        f"{LOSES_FRACTION:g} R, `loses the path` above (R = the circle's radius, "
        f"{meta['radius'] * 1e3:g} mm); `diverged`: the run stopped on a fault (its metrics "
        f"cover the time it reached).",
        "",
        "Also in table1.json: IAE_tracking (integral of |X - X_ref|), max tracking error, wall "
        "times, and each run's message.",
        "",
    ]
    path.write_text("\n".join(lines))


def comparison_figure(path: Path, rows: list[dict]) -> None:
    """Trajectories (top) and radial errors (bottom) per payload, PDC and CTC overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from cosim.observer.results import read_csv

    payloads = sorted({r["delta_m"] for r in rows})
    fig, axes = plt.subplots(2, len(payloads), figsize=(4.2 * len(payloads), 7.5), squeeze=False)
    colours = {"pdc": "tab:blue", "ctc": "tab:red"}
    labels = {"pdc": "TS-PDC", "ctc": "CTC"}
    for j, m in enumerate(payloads):
        ax_t, ax_e = axes[0][j], axes[1][j]
        drawn_ref = False
        for r in rows:
            if r["delta_m"] != m:
                continue
            csv = Path(r["output_dir"]) / "results.csv"
            if not csv.exists():
                continue
            d = read_csv(csv)
            c = r.get("circle") or {}
            xc, yc, R = c.get("xc"), c.get("yc"), c.get("radius")
            if xc is None or "plant.x" not in d:
                continue
            if not drawn_ref:
                th = np.linspace(0, 2 * np.pi, 400)
                ax_t.plot(
                    1e3 * (xc + R * np.cos(th)),
                    1e3 * (yc + R * np.sin(th)),
                    "k--",
                    lw=1,
                    label="reference",
                )
                drawn_ref = True
            x, y, t = d["plant.x"], d["plant.y"], d["time"]
            tag = labels[r["controller"]] + ("" if r.get("status") == "ok" else f" ({r['status']})")
            ax_t.plot(1e3 * x, 1e3 * y, color=colours[r["controller"]], lw=1.1, label=tag)
            ax_e.plot(
                t,
                1e3 * (np.hypot(x - xc, y - yc) - R),
                color=colours[r["controller"]],
                lw=1.0,
                label=tag,
            )
        ax_t.set_title(f"delta_m = {m:g} kg")
        ax_t.set_xlabel("x [mm]")
        ax_t.set_ylabel("y [mm]")
        ax_t.set_aspect("equal", adjustable="datalim")
        ax_t.legend(fontsize=8)
        ax_e.set_xlabel("t [s]")
        ax_e.set_ylabel("radial error [mm]")
        ax_e.grid(True)
        ax_e.legend(fontsize=8)
    fig.suptitle("Allouche et al. 2017, Figs. 4, 6, 8: trajectory and radial error")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class _Refused(Exception):
    """Bad options or a refused run: exit status 2, with this message."""


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise _Refused(f"--{what} {text!r}: expected numbers separated by commas") from None
    bad = [v for v in values if not math.isfinite(v)]
    if bad:
        raise _Refused(
            f"--{what} {text!r}: {bad[0]!r} is not a finite number; allowed: "
            f"finite numbers separated by commas"
        )
    return values


def _distinct(items: list, what: str, text: str, name) -> None:
    """Refuse an item given twice (two rows would write the same run directory)."""
    seen: dict[str, object] = {}
    for item in items:
        key = name(item)
        if key in seen:
            detail = f" (as {seen[key]!r} and {item!r})" if seen[key] != item else ""
            raise _Refused(
                f"--{what} {text!r}: {key} given twice{detail}: the two rows would "
                f"share one run directory; allowed: each value once"
            )
        seen[key] = item


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as e:
        return EXIT_OK if e.code in (0, None) else EXIT_BAD_INPUT
    out = Path(args.output_dir)
    try:
        if args.scenario is None:  # the shipped one (a checkout's, or the package's copy)
            try:
                args.scenario = str(default_scenario())
            except Exception as e:  # noqa: BLE001 - ScenarioError: no scenarios shipped
                raise _Refused(str(e)) from None
        controllers, payloads = _selection(args)
        runs, eps, stop_time = _plan(args, controllers, payloads, out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _Refused(f"--output-dir {out}: {e}") from None
        t_all = time.perf_counter()
        with signals.deferred() as sig:
            rows = _run_all(args, runs, sig)
            interrupted = sig.signum
    except _Refused as e:
        print(f"cosim table1: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    total = time.perf_counter() - t_all
    radius = next(((r.get("circle") or {}).get("radius") for r in rows if r.get("circle")), 0.007)
    command = "cosim table1" + (
        ""
        if argv is None and len(sys.argv) <= 1
        else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    meta = {
        "command": command.strip(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "scenario": str(Path(args.scenario).resolve().relative_to(REPO))
        if Path(args.scenario).resolve().is_relative_to(REPO)
        else args.scenario,
        "eps": eps,
        "stop_time": stop_time,
        "total_wall_s": total,
        "radius": radius,
    }
    if interrupted:
        meta["interrupted"] = signals.signal_name(interrupted)
        code = _write(out, rows, meta, args)
        print(
            f"cosim table1: error: interrupted by {signals.signal_name(interrupted)} after "
            f"{len(rows)} run(s) (a run stopped early has status interrupted); table1.json "
            f"says so; run the command again for the whole table",
            file=sys.stderr,
        )
        return signals.exit_status(interrupted)
    code = _write(out, rows, meta, args)
    if code == EXIT_OK and not args.quiet:
        print((out / "table1.md").read_text())
        print(
            f"table1: written to {out} (table1.json, table1.md"
            + ("" if args.no_plots else ", table1_comparison.png")
            + f") in {total:.1f} s"
        )
    return code


def _selection(args) -> tuple[list[str], list[float]]:
    """The controllers and payloads asked for (``--controllers``, ``--payloads``)."""
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise _Refused(f"--controllers {args.controllers!r}: allowed: pdc, ctc")
    _distinct(controllers, "controllers", args.controllers, str)
    payloads = _floats(args.payloads, "payloads")
    if not payloads:
        raise _Refused(
            f"--payloads {args.payloads!r}: no payload given; allowed: payloads in "
            f"kg separated by commas, e.g. --payloads 0,0.816,1.632"
        )
    _distinct(payloads, "payloads", args.payloads, lambda m: f"{m:g} kg")
    if args.eps is not None and not (args.eps > 0 and math.isfinite(args.eps)):
        raise _Refused(f"--eps {args.eps!r}: must be a positive number of seconds")
    return controllers, payloads


#: The scenario options table1 sets itself, and the option of table1 that gives each.
PER_ROW_OPTIONS = {
    "controller": "--controllers pdc,ctc",
    "payload": "--payloads 0,0.816,1.632",
    "eps": "--eps 1e-4",
}


def _per_row_variables(s) -> dict[str, str]:
    """``instance.variable`` -> the scenario option table1 sets it through."""
    found = {}
    for name in PER_ROW_OPTIONS:
        opt = s.options.get(name)
        if opt is None:
            continue
        found.update({v: name for v in opt.set})
        for edits in opt.variants.values():  # a variant that is a table of edits
            fmus = edits.get("fmus", {}) if isinstance(edits, dict) else {}
            for inst, spec in fmus.items() if isinstance(fmus, dict) else ():
                for table in ("parameters", "inputs"):
                    values = spec.get(table, {}) if isinstance(spec, dict) else {}
                    found.update({f"{inst}.{v}": name for v in values})
    return found


def _check_sets(args, s) -> None:
    """Refuse a ``--set`` of what the table sets per run: it would override every row."""
    mine = _per_row_variables(s)
    for a in args.set:
        name = a.partition("=")[0].strip()
        if name in mine:
            opt = mine[name]
            flag = PER_ROW_OPTIONS[opt].split()[0]
            raise _Refused(
                f"--set {a!r}: {name} is set by the table for each row ([options.{opt}] of "
                f"{s.source}, from {flag}); a --set would override every row's value; "
                f"allowed: {flag} (e.g. {PER_ROW_OPTIONS[opt]}), and --set of other variables"
            )


def _plan(args, controllers: list[str], payloads: list[float], out: Path) -> tuple:
    """Every row's scenario built and checked as ``cosim run`` checks it before it starts
    (:func:`cosim.app.cli.prepare`, :func:`cosim.app.cli.finish_prepare`,
    :func:`cosim.scenario.prepare.check_before_writing`), before anything is written. Returns
    ([(controller, payload, run directory, cosim run argv)], epsilon_t [s], stop time [s])."""
    from cosim import scenario as sc
    from cosim.app import cli
    from cosim.scenario import checks
    from cosim.scenario.prepare import check_before_writing

    runs, built = [], set()
    try:
        checks.check_output_dir(out, "--output-dir")
        base = sc.load(args.scenario)
        for name in PER_ROW_OPTIONS:
            if name not in base.options:
                raise sc.ScenarioError(f"{args.scenario} has no [options.{name}]")
        for controller in controllers:  # a --set of what the table sets: in table1's words
            _check_sets(args, sc.apply_option(base, "controller", controller))
    except sc.ScenarioError as e:
        raise _Refused(str(e)) from None
    for controller in controllers:
        for m in payloads:
            run_dir = out / run_name(controller, m)
            argv = _run_argv(args.scenario, controller, m, run_dir, args)
            try:
                run_args = cli.build_parser().parse_args(cli._join_negative_values(argv))
            except SystemExit:
                raise _Refused(f"the run {run_dir.name}: bad command line {argv}") from None
            try:
                s = cli.prepare(run_args, build=False)
                build_key = (s.build_hook, str(s.build_dir), s.build_fmi_version)
                run_args.no_build = run_args.no_build or build_key in built  # built once
                built.add(build_key)
                s = cli.finish_prepare(run_args, s)
                check_before_writing(s, run_dir, plots=not args.no_plots)
            except sc.ScenarioError as e:
                raise _Refused(
                    f"the run {run_dir.name} ({controller}, delta_m = {m:g} kg): {e}"
                ) from None
            runs.append((controller, m, run_dir, argv, s))
    s = runs[0][4]
    return [r[:4] for r in runs], s.base_step, s.stop_time


def _run_all(args, runs: list[tuple], sig=None) -> list[dict]:
    """The runs of :func:`_plan`, in this process; their rows with a verdict. After
    SIGINT/SIGTERM (``sig.signum``) the rows so far (the last one interrupted)."""
    rows: list = []
    for controller, m, run_dir, argv in runs:
        if sig is not None and sig.signum:
            return rows
        if not args.quiet:
            print(
                f"table1: {controller} delta_m = {m:g} kg -> {run_dir}", file=sys.stderr, flush=True
            )
        t0 = time.perf_counter()
        code, err = _run_one(argv)
        row = _row(controller, m, run_dir, code, err, time.perf_counter() - t0)
        if code == EXIT_BAD_INPUT:
            raise _Refused(f"the run {run_dir.name} was refused:\n{err}")
        radius = (row.get("circle") or {}).get("radius") or 0.007
        row["verdict"] = verdict(row, radius)
        rows.append(row)
        if not args.quiet:
            print(
                f"  {row['status']}: IAE = {_fmt(row.get('IAE'))} m*s, ISV = "
                f"{_fmt(row.get('ISV'))} N^2*s, max radial error = "
                f"{_fmt(row.get('max_radial_error'), 1e3, 3)} mm, {row['verdict']}",
                file=sys.stderr,
                flush=True,
            )
    return rows


def _write(out: Path, rows: list[dict], meta: dict, args) -> int:
    """table1.json, table1.md and (unless --no-plots) the comparison figure."""
    from cosim.observer.results import write_json

    data = {
        "rows": rows,
        "paper": PAPER,
        "units": {
            "IAE": "m*s",
            "IAE_tracking": "m*s",
            "ISV": "N^2*s",
            "max_radial_error": "m",
            "max_tracking_error": "m",
            "delta_m": "kg",
            "eps": "s",
        },
        "paper_units_guess": {
            "IAE": PAPER_IAE_UNIT_GUESS[0],
            "ISV": PAPER_ISV_UNIT_GUESS[0],
            "IAE_scale_to_SI": PAPER_IAE_UNIT_GUESS[1],
        },
        "verdict_thresholds": {
            "tracks": f"max_radial_error <= {TRACKS_FRACTION} * radius",
            "degraded": f"max_radial_error <= {LOSES_FRACTION} * radius",
            "loses the path": "above",
        },
        **meta,
    }
    try:
        write_json(out / "table1.json", data)
        write_markdown(out / "table1.md", rows, meta)
    except OSError as e:
        print(f"cosim table1: error: cannot write the table: {e}", file=sys.stderr)
        return EXIT_FAILED
    if not args.no_plots:
        try:
            comparison_figure(out / "table1_comparison.png", rows)
        except Exception as e:  # noqa: BLE001 - the table is written; report the figure
            print(
                f"cosim table1: error: comparison figure: {type(e).__name__}: {e}", file=sys.stderr
            )
            return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
