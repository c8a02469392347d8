"""Figures and summary of the robustness studies (docs/robustness.md).

    .venv/bin/python studies/robustness_report.py \
        --grid out/sweeps/robustness_grid --kt out/sweeps/robustness_kt \
        --mc out/sweeps/robustness_mc --figures docs/figures --json out/robustness.json

Reads each study's ``sweep.parquet`` (written by ``cosim sweep``) and draws:

* ``robustness_grid.png``: the maximum radial error [mm] over omega x payload, one panel per
  controller variant; runs that lost the path are crossed; the line where the linearised
  closed loop at the circle's centre loses stability (``stability_margin = 0``) where the
  margin was recorded;
* ``robustness_ratio.png``: the radial IAE of each PDC variant over the CTC's, cell by cell
  (log2 scale: blue = the PDC better);
* ``robustness_kt.png``: radial IAE against the transmission stiffness k_t, per epsilon_t
  and payload, per variant;
* ``robustness_mc.png``: the distribution (empirical CDF) of the maximum radial error per
  variant in the Monte Carlo study, and the probability of losing the path with its 95 %
  (Wilson) interval.

A run **loses the path** when it does not finish inside the workspace (status ``diverged``) or
its maximum radial error exceeds :data:`LOST_PATH` (half the circle's 7 mm radius).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

#: A run whose maximum radial error exceeds this has lost the path [m] (half the radius).
LOST_PATH = 0.0035
DESIGNS = {0: "min_gain", 1: "feasibility", 2: "matched"}
ORDER = [
    "CTC",
    "PDC min_gain",
    "PDC feasibility",
    "PDC matched",
    "PDC payload-aware",
    "CTC payload-aware",
]
COLORS = dict(
    zip(ORDER, ("tab:red", "tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:brown"))
)


CASES = {
    "ctc": "CTC",
    "ctc_payload_aware": "CTC payload-aware",
    "pdc_min_gain": "PDC min_gain",
    "pdc_feasibility": "PDC feasibility",
    "pdc_matched": "PDC matched",
    "pdc_min_gain_payload_aware": "PDC payload-aware",
}


def variant(row) -> str:
    """The controller variant of a run: its ``case`` label, else from its override columns."""
    if row.get("case") in CASES:
        return CASES[row["case"]]
    if str(row.get("options.controller", "pdc")) == "ctc":
        return "CTC"
    if _truthy(row.get("controller.payload_aware")) or _present(row.get("controller.m")):
        return "PDC payload-aware"
    d = row.get("controller.design")
    d = 0 if not _present(d) else int(d)
    return f"PDC {DESIGNS.get(d, d)}"


def _present(v) -> bool:
    return v is not None and not (isinstance(v, float) and math.isnan(v))


def _truthy(v) -> bool:
    return _present(v) and v not in (0, "0", False, "off", "no")


def lost(row) -> bool:
    """Diverged, or on the path farther than :data:`LOST_PATH`; a run that did not start
    (status ``error``: e.g. no PDC design at that omega) is not a lost path (see ``usable``)."""
    if row.get("status") == "diverged":
        return True
    if row.get("status") != "ok":
        return False
    e = row.get("max_radial_error")
    return not _present(e) or e > LOST_PATH


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _load(directory: Path):
    import pandas as pd

    df = pd.read_parquet(Path(directory) / "sweep.parquet")
    df["variant"] = [variant(r) for r in df.to_dict("records")]
    df["lost"] = [lost(r) for r in df.to_dict("records")]
    # a run that ended in error has no meaningful metrics (an initialization that failed
    # leaves zero rows, whose integrals are 0): blank them
    df["usable"] = df["status"].isin(["ok", "diverged"])
    for c in (
        "IAE",
        "IAE_tracking",
        "ISV",
        "max_radial_error",
        "max_tracking_error",
        "membership_spread",
        "stability_margin",
    ):
        if c in df.columns:
            df.loc[~df["usable"], c] = float("nan")
    return df


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _axes_chunk(fig) -> dict[str, str]:
    """The PNG text chunk ``Axes`` (each axis's labels, JSON): a test reads what a figure shows."""
    from cosim.sweep.analysis import axes_metadata

    return axes_metadata(fig)


def _panels(n: int):
    """A figure of n heat-map panels, three per row, room for a colour bar at the right."""
    rows = max(1, math.ceil(n / 3))
    fig = _figure((11.5, 3.5 * rows))
    fig.subplots_adjust(
        left=0.06, right=0.91, bottom=0.1 / rows + 0.03, top=0.9, wspace=0.3, hspace=0.45
    )
    axes = list(fig.subplots(rows, 3, squeeze=False).flat)
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def _grid_axes(df, key_x="controller.omega", key_y="options.payload"):
    xs = sorted(df[key_x].dropna().unique())
    ys = sorted(df[key_y].dropna().unique())
    return xs, ys


def _cells(sub, xs, ys, col, key_x="controller.omega", key_y="options.payload"):
    import numpy as np

    z = np.full((len(ys), len(xs)), np.nan)
    for r in sub.to_dict("records"):
        if r.get(key_x) in xs and r.get(key_y) in ys and _present(r.get(col)):
            z[ys.index(r[key_y]), xs.index(r[key_x])] = r[col]
    return z


def grid_figures(df, figdir: Path) -> dict:
    import numpy as np
    from matplotlib.colors import LogNorm, TwoSlopeNorm

    xs, ys = _grid_axes(df)
    variants = [v for v in ORDER if v in set(df["variant"])]
    summary: dict = {"omega": xs, "payload": ys, "variants": {}}
    fig, axes = _panels(len(variants))
    norm = LogNorm(vmin=0.05, vmax=20.0)
    im = None
    for ax, v in zip(axes, variants):
        sub = df[df["variant"] == v]
        err = _cells(sub, xs, ys, "max_radial_error") * 1e3
        lost_z = _cells(sub.assign(lost_f=sub["lost"].astype(float)), xs, ys, "lost_f")
        im = ax.imshow(
            np.clip(err, 0.05, 20.0),
            origin="lower",
            aspect="auto",
            norm=norm,
            cmap="viridis",
            extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5),
        )
        yy, xx = np.nonzero(lost_z == 1.0)
        ax.plot(xx, yy, "x", color="red", ms=4, mew=1)
        nd = _cells(sub.assign(nd=(~sub["usable"]).astype(float)), xs, ys, "nd")
        ny, nx = np.nonzero(nd == 1.0)
        ax.plot(nx, ny, "s", color="0.6", ms=5)
        if "stability_margin" in sub.columns:
            m = _cells(sub, xs, ys, "stability_margin")
            if np.isfinite(m).any() and np.nanmin(m) < 0 < np.nanmax(m):
                ax.contour(
                    np.arange(len(xs)),
                    np.arange(len(ys)),
                    m,
                    levels=[0.0],
                    colors="white",
                    linewidths=1.5,
                )
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], fontsize=7)
        step = max(1, len(ys) // 6)
        ax.set_yticks(range(0, len(ys), step), [f"{y:g}" for y in ys[::step]], fontsize=7)
        ax.set_xlabel("omega [rad/s]", fontsize=8)
        ax.set_ylabel("payload [kg]", fontsize=8)
        ax.set_title(v, fontsize=9)
        n_lost = int(np.nansum(lost_z == 1.0))
        summary["variants"][v] = {
            "cells": int(np.isfinite(err).sum()),
            "lost": n_lost,
            "no_run": int(np.nansum(nd == 1.0)),
            "median_max_radial_error_mm": float(np.nanmedian(err)),
            "lost_cells": [[xs[i], ys[j]] for j, i in zip(yy.tolist(), xx.tolist())],
        }
    cax = fig.add_axes((0.93, 0.1, 0.012, 0.78))
    fig.colorbar(im, cax=cax, label="max radial error [mm]")
    fig.suptitle(
        "max radial error over omega x payload (red x: path lost; grey square: no "
        "design; white line: linearised stability boundary)",
        fontsize=9,
    )
    fig.savefig(figdir / "robustness_grid.png", dpi=110, metadata=_axes_chunk(fig))

    ctc = df[df["variant"] == "CTC"]
    pdcs = [v for v in variants if v != "CTC"]
    if len(ctc) and pdcs:
        fig, axes = _panels(len(pdcs))
        c = _cells(ctc, xs, ys, "IAE")
        norm = TwoSlopeNorm(vcenter=0.0, vmin=-4.0, vmax=4.0)
        for ax, v in zip(axes, pdcs):
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.log2(_cells(df[df["variant"] == v], xs, ys, "IAE") / c)
            im = ax.imshow(
                np.clip(ratio, -4, 4), origin="lower", aspect="auto", norm=norm, cmap="RdBu_r"
            )
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], fontsize=7)
            step = max(1, len(ys) // 6)
            ax.set_yticks(range(0, len(ys), step), [f"{y:g}" for y in ys[::step]], fontsize=7)
            ax.set_xlabel("omega [rad/s]", fontsize=8)
            ax.set_ylabel("payload [kg]", fontsize=8)
            ax.set_title(f"{v} / CTC", fontsize=9)
            fin = ratio[np.isfinite(ratio)]
            summary["variants"][v]["iae_ratio_to_ctc"] = {
                "median": float(2 ** np.median(fin)) if fin.size else None,
                "better_cells": int((fin < 0).sum()),
                "cells": int(fin.size),
            }
        cax = fig.add_axes((0.93, 0.1, 0.012, 0.78))
        fig.colorbar(im, cax=cax, label="log2(IAE ratio) [-]")
        fig.suptitle(
            "radial IAE of each variant over the CTC's, cell by cell (blue: better than the CTC)",
            fontsize=9,
        )
        fig.savefig(figdir / "robustness_ratio.png", dpi=110, metadata=_axes_chunk(fig))
    return summary


def kt_figure(df, figdir: Path) -> dict:
    variants = [v for v in ORDER if v in set(df["variant"])]
    kts = sorted(df["plant.k_t"].dropna().unique())
    eps_key = "coupling_eps"
    df = df.copy()
    df[eps_key] = [
        (
            "0 (iterate)"
            if r.get("coupling.algebraic_loops") == "iterate"
            else f"{r.get('options.eps', float('nan')) * 1e3:g} ms"
        )
        for r in df.to_dict("records")
    ]
    payloads = sorted(df["options.payload"].dropna().unique())
    fig = _figure((3.6 * len(payloads), 3.4))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.15, top=0.86, wspace=0.25)
    axes = fig.subplots(1, len(payloads), squeeze=False)[0]
    out: dict = {}
    eps_values = sorted(df[eps_key].unique())
    styles = dict(zip(eps_values, ("-", "--", ":")))
    for ax, p in zip(axes, payloads):
        for v in variants:
            for e in eps_values:
                sub = df[
                    (df["variant"] == v) & (df["options.payload"] == p) & (df[eps_key] == e)
                ].sort_values("plant.k_t")
                if not len(sub):
                    continue
                ax.plot(
                    sub["plant.k_t"],
                    sub["IAE"] * 1e6,
                    styles[e],
                    marker="o",
                    ms=3,
                    color=COLORS[v],
                    label=v if e == eps_values[0] else None,
                )
                out.setdefault(f"{p:g} kg", {}).setdefault(v, {})[e] = {
                    f"{k:g}": (None if not _present(i) else float(i))
                    for k, i in zip(sub["plant.k_t"], sub["IAE"])
                }
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("k_t [N/m]")
        ax.set_title(f"payload {p:g} kg", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        # every panel its own label: the panels' scales are not shared
        ax.set_ylabel("radial IAE [um s]")
    from matplotlib.lines import Line2D

    handles, _ = axes[-1].get_legend_handles_labels()
    handles += [Line2D([], [], color="k", ls=styles[e], label=f"eps {e}") for e in eps_values]
    axes[-1].legend(handles=handles, fontsize=6, loc="best")
    fig.suptitle(
        f"radial IAE against the transmission stiffness (k_t: {kts[0]:g} .. {kts[-1]:g} N/m)",
        fontsize=9,
    )
    fig.savefig(figdir / "robustness_kt.png", dpi=110, metadata=_axes_chunk(fig))
    return out


def mc_figure(df, figdir: Path) -> dict:
    """Draw ``robustness_mc.png`` (see :func:`mc_draw`) into ``figdir``; its PNG text chunk
    ``Axes`` holds each axis's labels (JSON), so that a test can read what it shows."""
    fig, out = mc_draw(df)
    fig.savefig(figdir / "robustness_mc.png", dpi=110, metadata=_axes_chunk(fig))
    return out


def mc_draw(df):
    """The Monte Carlo figure and its summary: the empirical CDF of the maximum radial error
    [mm] per variant, and the probability of losing the path [%] per variant as horizontal
    bars (the variants' names never overlap), each with its 95 % (Wilson) interval and its
    count written beside it, so that a bar of zero is seen and read; each variant in its
    colour of the report's other figures (:data:`COLORS`)."""
    import numpy as np

    variants = [v for v in ORDER if v in set(df["variant"])]
    fig = _figure((10, 3.6))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.15, top=0.88, wspace=0.55)
    ax, bx = fig.subplots(1, 2)
    out: dict = {}
    for v in variants:
        sub = df[df["variant"] == v]
        e = np.sort(np.where(sub["status"] == "ok", sub["max_radial_error"], np.inf)) * 1e3
        ax.step(
            np.minimum(e, 25.0),
            np.arange(1, len(e) + 1) / len(e),
            where="post",
            label=v,
            color=COLORS[v],
        )
        n, n_lost = len(sub), int(sub["lost"].sum())
        out[v] = _mc_summary(sub, e, n, n_lost)
    _mc_bars(bx, variants, out)
    ax.axvline(LOST_PATH * 1e3, color="k", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel("max radial error [mm] (runs that left the workspace: at 25)")
    ax.set_xlim(0.08, 30.0)
    ax.set_ylabel("fraction of runs [-]")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(
        "Monte Carlo: plant parameters perturbed, payload uniform on [0, 1.632] kg", fontsize=9
    )
    return fig, out


def _mc_summary(sub, e, n: int, n_lost: int) -> dict:
    import numpy as np

    lo, hi = wilson(n_lost, n)
    fin = e[np.isfinite(e)]
    return {
        "runs": n,
        "lost": n_lost,
        "p_lost": n_lost / n if n else None,
        "p_lost_95": [lo, hi],
        "diverged": int((sub["status"] != "ok").sum()),
        "max_radial_error_mm": {
            q: float(np.percentile(fin, p)) if fin.size else None
            for q, p in (("p50", 50), ("p90", 90), ("p99", 99))
        },
    }


def _mc_bars(bx, variants: list[str], out: dict) -> None:
    """P(path lost) [%] per variant, top to bottom in the report's order: a bar with an
    outline, a marker at its end (a bar of zero is a marker on the axis) and ``k / n`` written
    past its interval's end."""
    ends = [100 * out[v]["p_lost_95"][1] for v in variants if out[v]["runs"]]
    room = max([1.0, *ends])
    for k, v in enumerate(variants):
        o = out[v]
        if not o["runs"]:
            continue
        p, (lo, hi) = 100 * o["p_lost"], (100 * x for x in o["p_lost_95"])
        y = len(variants) - 1 - k
        c = COLORS[v]
        bx.barh(y, p, height=0.6, color=c, alpha=0.6, edgecolor=c, linewidth=1.2)
        bx.errorbar(p, y, xerr=[[p - lo], [hi - p]], fmt="o", color=c, ms=4, capsize=3)
        bx.text(
            hi + 0.03 * room,
            y,
            f"{o['lost']} / {o['runs']} ({p:.1f} %)",
            va="center",
            fontsize=7,
            color="k",
        )
    bx.set_yticks(range(len(variants)), variants[::-1], fontsize=7)
    bx.set_ylim(-0.6, len(variants) - 0.4)
    # a little left of 0: a bar of zero's marker is drawn whole, not cut by the frame
    bx.set_xlim(-0.03 * room, room * 1.45)
    bx.set_xlabel("P(path lost) [%] (95 % Wilson interval; k / n runs written)")
    bx.set_ylabel("controller variant")
    bx.grid(True, axis="x", alpha=0.3)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--grid", type=Path, help="output directory of the omega x payload study")
    p.add_argument("--kt", type=Path, help="output directory of the eps x k_t study")
    p.add_argument("--mc", type=Path, help="output directory of the Monte Carlo study")
    p.add_argument("--figures", type=Path, default=Path("docs/figures"))
    p.add_argument("--json", type=Path, help="write the summary here")
    a = p.parse_args(argv)
    a.figures.mkdir(parents=True, exist_ok=True)
    summary = {"lost_path_m": LOST_PATH}
    for key, d, f in (
        ("grid", a.grid, grid_figures),
        ("kt", a.kt, kt_figure),
        ("mc", a.mc, mc_figure),
    ):
        if d is None:
            continue
        if not (d / "sweep.parquet").is_file():
            print(
                f"robustness_report: --{key} {d}: no sweep.parquet there (run the study first)",
                file=sys.stderr,
            )
            return 2
        df = _load(d)
        summary[key] = f(df, a.figures)
        summary[key + "_runs"] = {"runs": len(df), "status": df["status"].value_counts().to_dict()}
    text = json.dumps(summary, indent=1, default=str)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
