"""What a study's table shows: every metric against every swept parameter
(:func:`make_plots`), and the order of convergence in a swept step against a fine-step
reference (:func:`convergence_analysis`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from .journal import PLOTS_DIR, SIGNALS_DIR, atomic_write, json_safe
from .labels import axis_labels
from .study import Study

__all__ = ["make_plots", "convergence_analysis"]


_DEFAULT_METRICS = ("IAE", "IAE_tracking", "ISV", "max_radial_error")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _label(key: str, value: Any) -> str:
    short = key.split(".")[-1]
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{short}={value:g}"
    return "" if value is None else f"{short}={value}"


def _labels(keys, values) -> str:
    return ", ".join(filter(None, (_label(k, v) for k, v in zip(keys, values))))


def _auto_log(values, ratio: float) -> bool:
    vals = [v for v in values if isinstance(v, (int, float)) and v == v]
    return bool(vals) and min(vals) > 0 and max(vals) / min(vals) >= ratio


def plotted_metrics(df, study: Study) -> list[str]:
    """The metrics a study's figures and summary show: ``[plots] metrics``, else the
    robot's usual four where the table has them, else every numeric metric column."""
    return (
        study.plots.get("metrics")
        or [m for m in _DEFAULT_METRICS if m in df.columns]
        or _metric_columns(df, study)
    )


def make_plots(df, study: Study, directory: Path) -> list[Path]:
    """Every metric against every swept numeric parameter, one line per combination of the
    other swept parameters (e.g. controller and payload). Non-ok runs are marked with x at
    the top of the axes. Returns the PNG paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cfg = study.plots
    derived = set(getattr(study, "derived", []))
    sampled = set(getattr(study, "sampled", []))
    # derived keys follow other keys; sampled keys take one value per sample: neither makes a
    # line or a facet (a sampled key can still be an x axis: a scatter)
    swept = [k for k in study.swept if k in df.columns and k not in derived]
    design = [k for k in swept if k not in sampled]
    metrics = plotted_metrics(df, study)
    unknown = [m for m in metrics if m not in df.columns]
    if unknown:  # the runs' metric names are known only now (a hook gives them)
        print(
            f"cosim sweep: plots.metrics: {', '.join(map(repr, unknown))} not in the table, "
            f"not plotted (metrics of the runs: "
            f"{', '.join(_metric_columns(df, study)) or 'none'})",
            file=sys.stderr,
        )
    metrics = [m for m in metrics if m in df.columns]
    if not metrics:
        return []
    xs = cfg.get("x") or [
        k for k in swept if _numeric(df[k].dropna().unique()) and df[k].nunique() > 1
    ]
    labels = axis_labels(study, [x for x in xs if x in df.columns], metrics)
    paths = []
    for x in xs:
        if x not in df.columns:
            continue
        others = [k for k in design if k != x]
        lines = cfg.get("lines") or others
        lines = [k for k in lines if k in others]
        facets = [k for k in others if k not in lines]
        facet_groups = df.groupby(facets, dropna=False, sort=False) if facets else [((), df)]
        for fkey, fdf in facet_groups:
            fkey = fkey if isinstance(fkey, tuple) else (fkey,)
            title = f"{study.name}: metrics against {labels[x].rsplit(' [', 1)[0]}"
            name = f"metrics_vs_{_slug(x)}"
            if facets:
                title += " (" + _labels(facets, fkey) + ")"
                name += "_" + "_".join(_slug(_label(k, v)) for k, v in zip(facets, fkey))
            p = directory / f"{name}.png"
            _metrics_figure(
                df, fdf, x, lines, metrics, cfg, title, p, scatter=x in sampled, labels=labels
            )
            paths.append(p)
    return paths


def _metrics_figure(
    df,
    fdf,
    x: str,
    lines: list[str],
    metrics: list[str],
    cfg: dict,
    title: str,
    path: Path,
    scatter: bool = False,
    labels: dict | None = None,
) -> None:
    """One figure: a panel per metric against ``x``, a line per combination of ``lines``;
    runs that are not ok marked with x at the top. Log axes from ``cfg`` (or "auto" over the
    whole table ``df``); a log x axis asked for where ``x`` has zero or negative values is a
    symmetric-log one (so that those runs are shown, and the label says so). Axis labels from
    ``labels`` (words and unit), ticks in engineering notation; a line's colour is fixed by its
    combination of ``lines`` over the whole table, so that one case has one colour in every
    figure of the study."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.transforms as mtransforms

    nm = len(metrics)
    ncols = 2 if nm == 4 else min(nm, 3)
    nrows = math.ceil(nm / ncols)
    fig, grid = plt.subplots(
        nrows, ncols, figsize=(3.4 * ncols, 2.7 * nrows), squeeze=False, dpi=90
    )
    flat = list(grid.flat)
    for ax in flat[nm:]:
        ax.set_visible(False)
    axes = flat[:nm]
    labels = labels or {}
    colours = _colours(df, lines)
    groups = list(fdf.groupby(lines, dropna=False, sort=False)) if lines else [((), fdf)]
    for lkey, ldf in groups:
        lkey = lkey if isinstance(lkey, tuple) else (lkey,)
        label = _labels(lines, lkey) or None
        colour = colours.get(label or "")
        ldf = ldf.sort_values(x)
        ok = ldf[ldf["status"] == "ok"]
        bad = ldf[ldf["status"] != "ok"]
        for ax, m in zip(axes, metrics):
            (line,) = ax.plot(
                ok[x], ok[m], "o" if scatter else "o-", ms=3, lw=1.2, label=label, color=colour
            )
            if len(bad):
                trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
                ax.plot(
                    bad[x],
                    [0.97] * len(bad),
                    "x",
                    color=line.get_color(),
                    transform=trans,
                    ms=6,
                    clip_on=False,
                )
    xlabel = labels.get(x, x)
    logx = cfg.get("logx", "auto")
    xscale = "linear"
    if logx is True or (logx == "auto" and _auto_log(df[x], 50)):
        xscale = "log" if _auto_log(df[x], 1.0) else "symlog"
    if xscale == "symlog":
        xlabel += " (symmetric log: 0 shown)"
    for ax, m in zip(axes, metrics):
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(labels.get(m, m), fontsize=8)
        if xscale == "symlog":
            ax.set_xscale("symlog", linthresh=_smallest_positive(df[x]))
        elif xscale == "log":
            ax.set_xscale("log")
        logy = cfg.get("logy", "auto")
        if logy is True or (logy == "auto" and _auto_log(df[m].dropna(), 30)):
            ax.set_yscale("log")
        _engineering_ticks(ax, xscale, _unit(xlabel))
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title + "  (x: run not ok)", fontsize=9)
    fig.tight_layout()
    if lines and len(groups) > 1:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(
            handles, labels, fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False
        )
    fig.savefig(path, bbox_inches="tight", metadata=axes_metadata(fig))
    plt.close(fig)


def axes_metadata(fig) -> dict[str, str]:
    """The PNG text chunk ``Axes``: per visible axis its ``x`` and ``y`` labels, ``xscale``,
    ``title``, whether it is a ``colorbar``, the figure's ``suptitle`` and ``lines`` (JSON), so that what a figure shows can be read
    without looking at it (``lines``: each labelled line's label and colour)."""
    from matplotlib.colors import to_hex

    axes = [
        {
            "x": ax.get_xlabel(),
            "y": ax.get_ylabel(),
            "xscale": ax.get_xscale(),
            "title": ax.get_title(),
            # a colour bar has one labelled axis: its scale's
            "colorbar": hasattr(ax, "_colorbar"),
            "suptitle": fig.get_suptitle(),
            "lines": [
                [ln.get_label(), to_hex(ln.get_color())]
                for ln in ax.get_lines()
                if not ln.get_label().startswith("_")
            ],
        }
        for ax in fig.axes
        if ax.get_visible()
    ]
    return {"Axes": json.dumps(axes)}


def _colours(df, lines: list[str]) -> dict[str, str]:
    """Line label -> colour, over the whole table (the same case the same colour in every
    figure and facet); the labels in the order the table first has them."""
    if not lines:
        return {}
    order = []
    for lkey, _ in df.groupby(lines, dropna=False, sort=False):
        label = _labels(lines, lkey if isinstance(lkey, tuple) else (lkey,))
        if label not in order:
            order.append(label)
    return {label: f"C{i % 10}" for i, label in enumerate(order)}


def _unit(label: str) -> str:
    """The unit in a label's last brackets ("epsilon_t [s]" -> "s"), "" if none."""
    head, sep, tail = label.rpartition("[")
    return tail.split("]", 1)[0] if sep else ""


def _smallest_positive(values) -> float:
    """The smallest positive value (the linear range of a symmetric-log axis), 1 if none."""
    pos = [float(v) for v in values if isinstance(v, (int, float)) and v == v and v > 0]
    return min(pos) if pos else 1.0


#: units whose SI prefixes read naturally on an axis (100u s, 2k N/m), unlike kg's "500m"
_PREFIXABLE = {"s", "m", "N", "Hz", "N/m", "rad/s", "m/s", "Pa"}


def _engineering_ticks(ax, xscale: str, unit: str = "") -> None:
    """Tick labels that do not collide: the x axis's major ticks only (minor ticks
    unlabelled), in engineering notation (1e-4 s as "100u") where the unit takes SI
    prefixes."""
    from matplotlib.ticker import EngFormatter, LogFormatterSciNotation, NullFormatter

    if unit in _PREFIXABLE:
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    elif xscale != "linear":
        ax.xaxis.set_major_formatter(LogFormatterSciNotation())
    ax.xaxis.set_minor_formatter(NullFormatter())
    if xscale == "linear":
        ax.xaxis.get_major_locator().set_params(nbins=5)
    ax.tick_params(axis="both", labelsize=7)


_META = {"start_time", "stop_time", "steps", "sim_wall_time_s", "wall_time_s", "pid", "index"}


def _metric_columns(df, study: Study) -> list[str]:
    import pandas as pd

    params = set(study.parameters)
    return [
        c
        for c in df.columns
        if c not in params
        and c not in _META
        and pd.api.types.is_numeric_dtype(df[c])
        and df[c].notna().any()
    ]


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_=" else "_" for ch in str(text))


# --------------------------------------------------------------------------------------
# convergence


def _signal_error(run: dict, ref: dict, names: list[str]) -> float:
    import numpy as np

    t, tr = np.asarray(run["time"]), np.asarray(ref["time"])
    tt, tref = np.round(t, 12), np.round(tr, 12)
    common, i1, i2 = np.intersect1d(tt, tref, return_indices=True)
    err = 0.0
    for n in names:
        a, b = np.asarray(run[n]), np.asarray(ref[n])
        if len(common) >= max(2, len(t) // 2):
            d = np.abs(a[i1] - b[i2])
        else:
            d = np.abs(a - np.interp(t, tr, b))
        err = max(err, float(np.max(d)) if len(d) else math.nan)
    return err


def _fit_order(h, e) -> float | None:
    import numpy as np

    pts = [(a, b) for a, b in zip(h, e) if a > 0 and b > 0 and math.isfinite(b)]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def convergence_analysis(df, study: Study, out: Path) -> dict:
    """Error of each run's saved signals against a fine-step reference, against the swept
    step (``[convergence] parameter``): ``convergence.csv``, ``convergence.json`` (fitted
    orders, the slope of log error against log step) and ``plots/convergence.png``."""
    import numpy as np
    import pandas as pd

    cfg = study.convergence
    p = cfg["parameter"]
    names = cfg["signals"]
    others = [k for k in study.swept if k != p and k in df.columns]
    group_keys = cfg.get("group") or others
    out = Path(out)
    records = []
    fits = {}
    groups = df.groupby(group_keys, dropna=False, sort=False) if group_keys else [((), df)]
    for gkey, gdf in groups:
        gkey = gkey if isinstance(gkey, tuple) else (gkey,)
        label = _labels(group_keys, gkey) or "all"
        ok = gdf[gdf["status"] == "ok"].sort_values(p)
        if ok.empty:
            continue
        ref_val = cfg.get("reference", "finest")
        refs = (
            ok
            if ref_val == "finest"
            else ok[np.isclose(ok[p].astype(float), float(ref_val), rtol=1e-9, atol=0.0)]
        )
        if refs.empty:  # the reference run of this group is not ok: no errors to compute
            print(
                f"cosim sweep: convergence {label}: the reference run ({p} = {ref_val}) is "
                f"not ok; no convergence figures for this group",
                file=sys.stderr,
            )
            continue
        ref_row = refs.iloc[0]
        ref_file = out / SIGNALS_DIR / f"{ref_row['run_id']}.npz"
        if not ref_file.exists():
            continue
        with np.load(ref_file) as z:
            ref = {k: z[k] for k in z.files}
        hs, es = [], []
        for _, r in gdf.sort_values(p).iterrows():
            rec = {
                **{k: v for k, v in zip(group_keys, gkey)},
                p: r[p],
                "run_id": r["run_id"],
                "status": r["status"],
                "reference": r["run_id"] == ref_row["run_id"],
                "error": math.nan,
            }
            f = out / SIGNALS_DIR / f"{r['run_id']}.npz"
            if r["status"] == "ok" and f.exists() and not rec["reference"]:
                with np.load(f) as z:
                    rec["error"] = _signal_error({k: z[k] for k in z.files}, ref, names)
                hs.append(float(r[p]))
                es.append(rec["error"])
            records.append(rec)
        fine = sorted(zip(hs, es))[:3]
        href = float(ref_row[p])
        fits[label] = {
            "order": _fit_order(hs, es),
            "reference_ratio": (min(hs) / href) if hs and href > 0 else None,
            "order_finest3": _fit_order([a for a, _ in fine], [b for _, b in fine]),
            "reference": {p: float(ref_row[p]), "run_id": ref_row["run_id"]},
            "points": len(hs),
            "h": hs,
            "error": es,
        }
    table = pd.DataFrame.from_records(records)
    atomic_write(out / "convergence.csv", lambda q: table.to_csv(q, index=False))
    info = {
        "parameter": p,
        "signals": names,
        "error": "max over time and signals of |signal - reference| at the common record times",
        "note": "reference_ratio = smallest compared step / reference step; with an "
        "error e(h) ~ C (h - h_ref) the fitted order is biased upwards unless "
        "the ratio is large (8: ~5 %)",
        "groups": fits,
    }
    atomic_write(
        out / "convergence.json",
        lambda q: q.write_text(json.dumps(json_safe(info), indent=1) + "\n"),
    )
    _plot_convergence(
        fits,
        p,
        names,
        study.name,
        out / PLOTS_DIR / "convergence.png",
        signal_labels(study, p, names),
    )
    return {k: {"order": v["order"], "order_finest3": v["order_finest3"]} for k, v in fits.items()}


def signal_labels(study: Study, p: str, names: list[str]) -> tuple[str, str]:
    """The convergence figure's axis labels: the swept step, and the error of the signals in
    their unit (the one unit they share, else "mixed units")."""
    from .labels import UNKNOWN, base_scenario, fmu_variables

    scenario = base_scenario(study)
    variables = fmu_variables(scenario) if scenario is not None else {}
    units = {
        variables.get(n.partition(".")[0], {}).get(n.partition(".")[2], ("", ""))[1] for n in names
    }
    unit = units.pop() if len(units) == 1 else "mixed units"
    x = axis_labels(study, [p], [], scenario=scenario)[p]
    return x, f"max |error| of {', '.join(names)} [{unit or UNKNOWN}]"


def _plot_convergence(
    fits: dict,
    p: str,
    names: list[str],
    title: str,
    path: Path,
    labels: tuple[str, str] | None = None,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(4.8, 3.6), dpi=90)
    allh: list[float] = []
    for label, f in fits.items():
        pts = sorted((h, e) for h, e in zip(f["h"], f["error"]) if e > 0 and math.isfinite(e))
        if not pts:
            continue
        h, e = zip(*pts)
        allh += h
        o, o3 = f["order"], f["order_finest3"]
        tag = (
            ""
            if o is None
            else f" (order {o:.2f}" + ("" if o3 is None else f"; finest 3: {o3:.2f}") + ")"
        )
        ax.loglog(h, e, "o-", ms=4, label=label + tag)
    if allh:
        h0, h1 = min(allh), max(allh)
        for k, ls in ((1, ":"), (2, "--")):
            yy = np.array([h0, h1]) ** k
            ax.loglog(
                [h0, h1],
                yy / yy[-1] * ax.get_ylim()[1] * 0.5,
                "k" + ls,
                lw=0.8,
                alpha=0.6,
                label=f"slope {k}",
            )
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    xlabel, ylabel = labels or (p, f"max |error| of {', '.join(names)}")
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.set_title(f"{title}: convergence against a fine-step reference", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.savefig(path, bbox_inches="tight", metadata=axes_metadata(fig))
    plt.close(fig)
