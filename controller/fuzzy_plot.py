"""Plots of one fuzzy navigation decision, drawn as thesis Figures 61-67 draw them (Leyden 2000, 5.3).

Uses matplotlib's object API with the Agg canvas (no pyplot state, no display), so it is safe in
a headless controller process. Angles on the x axis are the thesis's: relative to the heading,
negative = left, -180..180.

Supported: `plot_decision` (one PNG: Desired, Disallowed with its complement, and the fused set
with the MOM, COA and CLA angles, CLA's chosen subset -- labelled "largest area", or "held area"
when the cla-hold kept the previous direction's smaller one -- and, given `applied`, the steering
the navigator actually sent as a thick black line), `plot_figures` (Figs 64-67 as four PNGs).
Not modelled: the development tool's live display (5.3.6).
"""
from __future__ import annotations

import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from controller.fuzzy import DIRECTIONS, METHODS

METHOD_STYLE = {"MOM": ("tab:green", "--"), "COA": ("tab:red", ":"), "CLA": ("tab:blue", "-")}


def _axes_common(ax, ylabel):
    ax.set_xlim(-180, 180)
    ax.set_ylim(0, 1.05)
    ax.set_xticks(range(-180, 181, 45))
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)


def _draw_desired(ax, d):
    ax.fill_between(DIRECTIONS, d.desired, color="tab:green", alpha=0.35, step=None)
    ax.plot(DIRECTIONS, d.desired, color="tab:green")
    ax.axvline(d.target_angle, color="k", lw=0.8)
    ax.set_title(f"Desired Direction (target angle {d.target_angle:.1f} deg)", fontsize=9)
    _axes_common(ax, "mu")


def _draw_disallowed(ax, d):
    ax.fill_between(DIRECTIONS, d.disallowed, color="tab:red", alpha=0.35)
    ax.plot(DIRECTIONS, 1.0 - d.disallowed, color="tab:gray", lw=0.8, label="Not Disallowed")
    near = ", ".join(f"{k} {v:.2f}" for k, v in d.obstacle_strengths.items() if v)
    ax.set_title(f"Disallowed Direction (NEAR: {near or 'none'})", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    _axes_common(ax, "mu")


def subset_label(d):
    """What CLA's chosen subset is: the largest area, or the previous direction's area held."""
    return "held area (cla-hold, not the largest)" if "cla-hold" in d.flags else "largest area"


def _draw_fused(ax, d, methods=METHODS, applied=None):
    ax.fill_between(DIRECTIONS, d.fused, color="tab:purple", alpha=0.35)
    if d.cla_subset is not None and "CLA" in methods:
        sub = d.cla_subset
        ax.fill_between(DIRECTIONS[sub], d.fused[sub], color="tab:blue", alpha=0.35,
                        label=subset_label(d))
    for m in methods:
        a = d.angles[m]
        if a is not None:
            colour, style = METHOD_STYLE[m]
            ax.axvline(a, color=colour, ls=style, lw=1.5, label=f"{m} {a:.1f} deg")
    if applied is not None:
        ax.axvline(applied, color="black", lw=2.5, alpha=0.8, gid="applied",
                   label=f"applied {applied:.1f} deg")
    ax.set_title(f"Steering Angle = min(Desired, 1 - Disallowed); selected {d.method}",
                 fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7)
    _axes_common(ax, "mu")


def _save(fig, path):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png", dpi=80)
    return path


def decision_figure(decision, title=None, applied=None):
    """The Figure of plot_decision (its third axes: the fused set, angles and applied steering)."""
    fig = Figure(figsize=(7.0, 7.0))
    axes = fig.subplots(3, 1, sharex=True)
    _draw_desired(axes[0], decision)
    _draw_disallowed(axes[1], decision)
    _draw_fused(axes[2], decision, applied=applied)
    axes[2].set_xlabel("direction relative to heading (deg, negative = left)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_decision(decision, path, title=None, applied=None):
    """One PNG of the three fuzzy sets, the three defuzzified angles and `applied`, the steering
    the navigator sent (after a detour or keep-off; None: not marked); returns path."""
    return _save(decision_figure(decision, title, applied), path)


def plot_figures(decision, out_dir, prefix="fig"):
    """Figs 64 (fusion), 65 (MOM), 66 (COA), 67 (CLA) as four PNGs; returns their paths."""
    paths = []
    fig = Figure(figsize=(7.0, 5.0))
    axes = fig.subplots(3, 1, sharex=True)
    _draw_desired(axes[0], decision)
    _draw_disallowed(axes[1], decision)
    _draw_fused(axes[2], decision, methods=())
    fig.tight_layout()
    paths.append(_save(fig, os.path.join(out_dir, f"{prefix}64_fusion.png")))
    for number, method in zip((65, 66, 67), METHODS):
        fig = Figure(figsize=(7.0, 2.6))
        ax = fig.subplots(1, 1)
        _draw_fused(ax, decision, methods=(method,))
        ax.set_title(f"{method} defuzzification", fontsize=9)
        ax.set_xlabel("direction relative to heading (deg, negative = left)")
        fig.tight_layout()
        paths.append(_save(fig, os.path.join(out_dir, f"{prefix}{number}_{method.lower()}.png")))
    return paths
