"""The campaign's report: `report/index.html` with PNGs drawn by matplotlib.

* outcome rates (success / until / failure) per value of every axis that varies, and per mission;
* per mission the distributions that matter: map, the error of each leg against the room's true
  landmarks (box per leg) and, over the first two varying axes other than SEED, the mean absolute
  leg error (median over the cell's runs) and the share of correct maps (a heat map, or a line
  over one axis); fuzzy and navigate, the time to the target; every mission, collisions per run.
"""
from __future__ import annotations

import html
from pathlib import Path

OUTCOMES = ("success", "until", "failure")
LEG_SCALE_IN = 200.0            # the leg-error plot's range (the longest true edge is 135 in)
COLOURS = {"success": "#2a9d4b", "until": "#8ab4f8", "failure": "#d1495b"}


def varying(df, axis_names: list[str]) -> list[str]:
    names = [a for a in ["mission", "room", *axis_names] if a in df.columns and a not in ("MISSION", "ROOM")]
    out = []
    for a in names:
        if a not in out and df[a].astype(str).nunique() > 1:
            out.append(a)
    return out


def outcome_rates(df, axis: str):
    import pandas as pd
    t = pd.crosstab(df[axis].astype(str), df["outcome"], normalize="index")
    t = t.reindex(columns=[o for o in OUTCOMES if o in t.columns]).fillna(0.0)
    order = _order(df[axis])
    return t.reindex([str(v) for v in order])


def _order(series) -> list:
    """An axis's values in a natural order (numbers by value, else first appearance)."""
    vals = list(dict.fromkeys(series.dropna().tolist()))
    try:
        return sorted(vals, key=float)
    except (TypeError, ValueError):
        return vals


def write(df, axis_names: list[str], out: Path, title: str, description: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rep = out / "report"
    rep.mkdir(parents=True, exist_ok=True)
    unfinished = int((df["error"].fillna("") != "").sum()) if "error" in df else 0
    counts = ", ".join(f"{o} {int((df['outcome'] == o).sum())}" for o in OUTCOMES)
    parts = [f"<h1>{html.escape(title)}</h1>", f"<p>{html.escape(description)}</p>" if description else "",
             f"<p>{len(df)} runs; outcomes: {counts}; runs that could not finish (timeout, crash, "
             f"worker died): {unfinished} (column <code>error</code>)</p>",
             "<p>The table: <a href='../results.csv'>results.csv</a>, "
             "<a href='../results.parquet'>results.parquet</a>.</p>"]
    parts.append("<h2>Outcome rates per axis</h2>")
    for axis in varying(df, axis_names):
        rates = outcome_rates(df, axis)
        fig, ax = plt.subplots(figsize=(max(4, 0.6 * len(rates) + 2), 3))
        bottom = None
        for o in rates.columns:
            ax.bar(rates.index, rates[o], bottom=bottom, label=o, color=COLOURS[o])
            bottom = rates[o] if bottom is None else bottom + rates[o]
        ax.set_ylim(0, 1)
        ax.set_xlabel(axis)
        ax.set_ylabel("share of runs")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        name = f"outcomes_{_file(axis)}.png"
        _save(fig, rep / name)
        parts += [f"<h3>{html.escape(axis)}</h3>", f"<img src='{name}'>",
                  (rates.round(3)).to_html()]
    for mission in _order(df["mission"]):
        sub = df[df["mission"] == mission]
        parts.append(f"<h2>{html.escape(str(mission))} ({len(sub)} runs)</h2>")
        if mission == "map":
            parts += _map_section(sub, axis_names, rep, plt)
        if mission in ("fuzzy", "navigate") and "time_to_target_s" in sub:
            parts += _histogram(sub["time_to_target_s"].dropna(), "time to target (virtual s)",
                                rep / f"time_to_target_{mission}.png", plt)
        if "collisions" in sub:
            parts += _histogram(sub["collisions"].dropna(), "collisions per run",
                                rep / f"collisions_{mission}.png", plt, integer=True)
    page = rep / "index.html"
    page.write_text("<!doctype html><html><head><meta charset='utf-8'><title>" + html.escape(title) +
                    "</title><style>body{font-family:sans-serif;max-width:70em;margin:2em auto}"
                    "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
                    "</style></head><body>\n" + "\n".join(p for p in parts if p) + "\n</body></html>\n")
    return page


def _map_section(sub, axis_names, rep: Path, plt) -> list[str]:
    legs = [c for c in sub.columns if c.startswith("map_err_leg") and sub[c].notna().any()]
    parts = []
    if legs:
        fig, ax = plt.subplots(figsize=(6, 3))
        data = [sub[c].dropna().astype(float) for c in legs]
        ax.boxplot(data, tick_labels=[c[len("map_err_"):-len("_in")] for c in legs])
        ax.axhline(0, color="grey", lw=0.8)
        off = sum(int((d.abs() > LEG_SCALE_IN).sum()) for d in data)
        if off:                          # a wrapped distance (2**32 - n in) would flatten the rest
            ax.set_ylim(-LEG_SCALE_IN, LEG_SCALE_IN)
            ax.set_xlabel(f"{off} value(s) beyond +-{LEG_SCALE_IN:g} in not shown")
        ax.set_ylabel("robot - true edge (in)")
        ax.set_title("map error per leg")
        _save(fig, rep / "map_error_per_leg.png")
        parts += ["<h3>Map error per leg</h3>", "<img src='map_error_per_leg.png'>"]
    cells = [a for a in varying(sub, axis_names) if a not in ("SEED", "mission")][:2]
    if "map_mean_abs_err_pct" not in sub or not cells:
        return parts
    agg = sub.assign(map_correct=sub["map_correct"].astype("Float64")).groupby(
        [sub[a].astype(str) for a in cells]).agg(
        runs=("outcome", "size"), closed=("outcome", lambda s: float((s == "success").mean())),
        correct=("map_correct", "mean"), median_abs_err_pct=("map_mean_abs_err_pct", "median"),
        mean_abs_err_pct=("map_mean_abs_err_pct", "mean"))
    parts += ["<h3>Per cell</h3>", agg.round(3).reset_index().to_html(index=False)]
    if len(cells) == 2:
        rows, cols = [str(v) for v in _order(sub[cells[0]])], [str(v) for v in _order(sub[cells[1]])]
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        for ax, (metric, label, cmap, top) in zip(axes, (
                ("median_abs_err_pct", "median over runs of mean |leg error| (%)", "viridis_r", 100.0),
                ("correct", "share of correct maps", "RdYlGn", 1.0))):
            grid = agg[metric].unstack().reindex(index=rows, columns=cols).astype(float)
            im = ax.imshow(grid.values, cmap=cmap, aspect="auto", vmin=0, vmax=top)
            ax.set_xticks(range(len(cols)), cols)
            ax.set_yticks(range(len(rows)), rows)
            ax.set_xlabel(cells[1])
            ax.set_ylabel(cells[0])
            ax.set_title(label)
            for i in range(len(rows)):
                for j in range(len(cols)):
                    v = grid.values[i, j]
                    if v == v:         # one leg can be absurd (a wrapped distance): the scale stops at top
                        ax.text(j, i, f"{v:.2f}" if metric == "correct" else f"{v:.0f}" if v < 1e4 else f"{v:.0e}",
                                ha="center", va="center", fontsize=8,
                                color=_ink(im.cmap(im.norm(min(v, top)))))
            fig.colorbar(im, ax=ax)
    else:
        fig, ax = plt.subplots(figsize=(6, 3))
        order = [str(v) for v in _order(sub[cells[0]])]
        ax.plot(order, agg["median_abs_err_pct"].reindex(order), "o-", label="median |leg error| (%)")
        ax2 = ax.twinx()
        ax2.plot(order, agg["correct"].reindex(order).astype(float), "s--", color="#d1495b", label="correct")
        ax2.set_ylim(0, 1)
        ax.set_xlabel(cells[0])
        ax.set_ylabel("median of mean |leg error| (%)")
        ax2.set_ylabel("share of correct maps")
    _save(fig, rep / "map_cells.png")
    parts.append("<img src='map_cells.png'>")
    return parts


def _ink(rgba) -> str:
    """Black on a light cell, white on a dark one."""
    r, g, b = rgba[:3]
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"


def _histogram(values, label: str, path: Path, plt, integer: bool = False) -> list[str]:
    if not len(values):
        return [f"<p>{html.escape(label)}: no values</p>"]
    fig, ax = plt.subplots(figsize=(5, 2.8))
    if integer:
        top = int(values.max())
        ax.hist(values, bins=[x - 0.5 for x in range(top + 2)], color="#5477c4")
    else:
        ax.hist(values, bins=min(30, max(5, len(values) // 3)), color="#5477c4")
    ax.set_xlabel(label)
    ax.set_ylabel("runs")
    _save(fig, path)
    return [f"<h3>{html.escape(label)}</h3>", f"<img src='{path.name}'>",
            f"<p>median {values.median():.3g}, min {values.min():.3g}, max {values.max():.3g}</p>"]


def _file(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={"Software": None})
    import matplotlib.pyplot as plt
    plt.close(fig)
