"""Plots of a run, headless (matplotlib Agg): the trajectory in its room, and one sonar moment.

plot_trajectory: walls (by material), obstacles, lamps, the path coloured by the arbitrator's
  behaviour (a fixed behaviour -> colour table, BEHAVIOUR_COLOUR, so a colour means the same in
  every run; the legend lists only the behaviours that ran), start and end poses, the map's nodes
  (each labelled once with its location.map number, 0-based as the summary's `map`, and its type;
  the landmarks met again when the map closes drawn hollow; marker shapes in the legend), the
  target. Returns the legend's labels, the node labels and each behaviour's colour (for tests).
plot_sonar: the robot at a pose, its nine 30 deg beams and what each transducer read (inches);
  with no readings (no packet accepted yet) the beams' directions only. The title (with the
  caller's note: the time and the packet's age) is also the PNG's `Title` text chunk.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt                      # noqa: E402
from matplotlib.colors import to_hex                  # noqa: E402
from matplotlib.patches import Circle, Polygon, Wedge  # noqa: E402

from world.robot import sensor_mounts                 # noqa: E402

INCH = 0.0254
WALL_STYLE = {"smooth": ("black", "-"), "rough": ("saddlebrown", "-"), "absorbent": ("grey", "--")}
LANDMARK_MARK = {"concave": "s", "convex": "^", "door": "D"}
NODE_COLOUR = "purple"
NODE_NUMBERING = "nodes numbered 0.. as location.map"
# One colour per arbitrator layer (controller/behaviours/arbitrator.py LAYERS), the fuzzy
# navigator and no layer, the same in every run; a name not listed is drawn black.
BEHAVIOUR_COLOUR = {
    "obstacle_avoidance": "#e377c2",        # tab:pink
    "concave_corner": "#ff7f0e",            # tab:orange
    "convex_corner_or_door": "#8c564b",     # tab:brown
    "follow_light": "#bcbd22",              # tab:olive
    "follow_left_wall": "#1f77b4",          # tab:blue
    "follow_right_wall": "#17becf",         # tab:cyan
    "search_for_wall": "#2ca02c",           # tab:green
    "cruise": "#7f7f7f",                    # tab:grey
    "fuzzy": "#d62728",                     # tab:red
    "none": "#c7c7c7",                      # light grey: standing, no layer active
}
UNKNOWN_BEHAVIOUR_COLOUR = "#000000"
BEAM_HALF_DEG = 15.0


def _room_axes(room, title: str):
    fig, ax = plt.subplots(figsize=(8, 6.5), dpi=110)
    for w in room.walls:
        colour, style = WALL_STYLE.get(w.material, ("black", "-"))
        ax.plot([w.a[0], w.b[0]], [w.a[1], w.b[1]], color=colour, linestyle=style, linewidth=2.5)
    for ob in room.obstacles:
        if ob.shape == "circle":
            ax.add_patch(Circle(ob.centre, ob.radius, color="dimgrey", alpha=0.8))
        else:
            ax.add_patch(Polygon(ob.corners(), closed=True, color="dimgrey", alpha=0.8))
    for lamp in room.lights:
        ax.plot(*lamp.position, marker="*", color="gold", markersize=18, markeredgecolor="darkorange",
                linestyle="none", label="lamp")
    x0, y0, x1, y1 = room.bounds
    pad = 0.15
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.25)
    return fig, ax


def _robot(ax, pose, colour: str, label: str | None = None, radius: float = 0.15) -> None:
    x, y, h = pose
    ax.add_patch(Circle((x, y), radius, fill=False, edgecolor=colour, linewidth=1.8, label=label))
    th = math.radians(h)
    ax.annotate("", xy=(x + radius * 1.4 * math.cos(th), y + radius * 1.4 * math.sin(th)), xytext=(x, y),
                arrowprops={"arrowstyle": "->", "color": colour, "linewidth": 1.8})


def _rows(rows) -> list[tuple[float, float, float, float, str]]:
    out = []
    for r in rows:
        if isinstance(r, dict):
            out.append((float(r["t"]), float(r["x"]), float(r["y"]), float(r["heading_deg"]),
                        str(r.get("behaviour", ""))))
        else:
            t, x, y, h = (float(v) for v in r[:4])
            out.append((t, x, y, h, str(r[4]) if len(r) > 4 else ""))
    return out


def _landmark(lm) -> tuple[float, float, str, str]:
    if isinstance(lm, dict):
        label = str(lm.get("node", lm.get("label", "")))
        return float(lm["x"]), float(lm["y"]), str(lm.get("type", "")), label
    x, y = float(lm[0]), float(lm[1])
    return x, y, str(lm[2]) if len(lm) > 2 else "", str(lm[3]) if len(lm) > 3 else ""


def behaviour_colour(beh: str) -> str:
    return BEHAVIOUR_COLOUR.get(beh or "none", UNKNOWN_BEHAVIOUR_COLOUR)


def map_node_count(run_dir) -> int | None:
    """The number of nodes of the run's closed map (its location.map), None without one."""
    from controller.mapfile import MapError, read_location_map
    try:
        return len(read_location_map(Path(run_dir) / "location.map"))
    except (OSError, MapError):
        return None


def map_node(label: str, map_nodes: int | None) -> str:
    """The map node a node event recorded: the mapping behaviour numbers every landmark it meets,
    and when the map closes the last ones were the first nodes met again (numbers N, N+1, ... are
    nodes 0, 1, ... of an N-node map, as location.map and the summary number them)."""
    if map_nodes and label.isdigit():
        return str(int(label) % map_nodes)
    return label


def _path(ax, data) -> None:
    """The path in runs of one behaviour each, each run in its behaviour's fixed colour."""
    runs: list[tuple[str, list]] = []
    for _, x, y, _, beh in data:
        if runs and runs[-1][0] == beh:
            runs[-1][1].append((x, y))
        else:
            start = [runs[-1][1][-1]] if runs else []
            runs.append((beh, start + [(x, y)]))
    seen = set()
    for beh, pts in runs:
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=behaviour_colour(beh), linewidth=1.6,
                label=(beh or "none") if beh not in seen else None, gid=f"behaviour:{beh or 'none'}")
        seen.add(beh)


def _nodes(ax, landmarks, map_nodes) -> None:
    """Each map node labelled once where it was first recorded; a revisit (the closing of the
    map) is a hollow marker without a label. Marker shapes and the numbering are in the legend."""
    seen: set[str] = set()
    kinds: list[str] = []
    for lm in landmarks or []:
        x, y, kind, label = _landmark(lm)
        node, kind = map_node(label, map_nodes), kind.lower()
        marker = LANDMARK_MARK.get(kind, "o")
        if kind not in kinds:
            kinds.append(kind)
        if node in seen:
            ax.plot(x, y, marker=marker, markerfacecolor="none", markeredgecolor=NODE_COLOUR,
                    markersize=13, linestyle="none", label="node met again (map closed)")
            continue
        seen.add(node)
        ax.plot(x, y, marker=marker, color=NODE_COLOUR, markersize=9, linestyle="none")
        ax.annotate(f"{node} {kind}".strip(), (x, y), textcoords="offset points", xytext=(6, 6),
                    color=NODE_COLOUR, fontsize=9, gid="node-label")
    for kind in kinds:
        ax.plot([], [], marker=LANDMARK_MARK.get(kind, "o"), color=NODE_COLOUR, markersize=9,
                linestyle="none", label=f"{kind or 'unknown'} node")
    if kinds:
        ax.plot([], [], linestyle="none", label=NODE_NUMBERING)


def plot_trajectory(room, rows, out_png, landmarks=None, target=None, map_nodes=None) -> dict:
    """rows: dicts or tuples (t, x, y, heading_deg, behaviour); landmarks: dicts {x, y, type, node}
    or tuples (x, y, type, label); target: (x, y) or None (the room's own target is drawn too);
    map_nodes: the closed map's node count (map_node_count), to number revisits as the map does.
    Returns what was drawn: the legend's labels, the node labels and each behaviour's colour."""
    data = _rows(rows)
    fig, ax = _room_axes(room, f"{room.name}: trajectory")
    _path(ax, data)
    if data:
        _robot(ax, data[0][1:4], "green", "start")
        _robot(ax, data[-1][1:4], "red", "end")
    _nodes(ax, landmarks, map_nodes)
    for tgt in {tuple(t) for t in (target, room.target) if t}:
        ax.plot(*tgt, marker="X", color="crimson", markersize=13, linestyle="none", label="target")
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    legend = ax.legend(uniq.values(), uniq.keys(), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    drawn = {"legend": [t.get_text() for t in legend.get_texts()],
             "node_labels": [t.get_text() for t in ax.texts if t.get_gid() == "node-label"],
             "behaviour_colours": {ln.get_gid().split(":", 1)[1]: to_hex(ln.get_color())
                                   for ln in ax.lines if (ln.get_gid() or "").startswith("behaviour:")}}
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return drawn


def plot_sonar(room, pose, readings_in, out_png, sensor7_deg: int = 300, note: str | None = None) -> str:
    """pose (x, y, heading_deg); readings_in: the nine distance[] values in inches, or None (no
    packet yet: each beam's direction only); note: a second title line (the time, the packet's
    age). Returns the title drawn."""
    title = f"{room.name}: sonar at ({pose[0]:.2f}, {pose[1]:.2f}, {pose[2]:.0f} deg)"
    title += f"\n{note}" if note else ""
    fig, ax = _room_axes(room, title)
    x0, y0, h = pose
    th = math.radians(h)
    c, s = math.cos(th), math.sin(th)
    _robot(ax, pose, "blue")
    for i, (mx, my, ma) in enumerate(sensor_mounts(sensor7_deg)):
        px, py = x0 + mx * c - my * s, y0 + mx * s + my * c
        face = math.degrees(th + ma)
        if readings_in is None:
            ax.add_patch(Wedge((px, py), 0.3, face - BEAM_HALF_DEG, face + BEAM_HALF_DEG,
                               fill=False, edgecolor="tab:blue", linestyle=":"))
            continue
        reading = readings_in[i]
        rng = float(reading) * INCH
        ax.add_patch(Wedge((px, py), max(rng, 0.01), face - BEAM_HALF_DEG, face + BEAM_HALF_DEG,
                           color="tab:blue", alpha=0.15))
        ex, ey = px + rng * math.cos(math.radians(face)), py + rng * math.sin(math.radians(face))
        ax.plot([px, ex], [py, ey], color="tab:blue", linewidth=0.8)
        ax.plot(ex, ey, marker="o", color="tab:red", markersize=4)
        ax.annotate(f"{i}: {reading}", (ex, ey), textcoords="offset points", xytext=(4, 4), fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, metadata={"Title": title.replace("\n", "; ")})   # PNG tEXt, for viewers and tests
    plt.close(fig)
    return title
