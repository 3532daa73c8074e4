"""The pictures a run leaves (trajectory.png, decision_*.png), read back from their plotting data
(the labels and colours each plot function returns or its Figure holds) and their pixels."""
import numpy as np
import pytest
from PIL import Image

from controller import fuzzy, fuzzy_plot
from controller.behaviours.arbitrator import LAYERS
from controller.blackboard import Node
from controller.mapfile import location_map_bytes
from world.plot import BEHAVIOUR_COLOUR, map_node_count, plot_trajectory
from world.room import load_room

# The map run (thesis-fig81, seed 1): nine node events, the last three the first three met again
# when the map closed with six nodes (location.map and the summary number them 0..5).
NODE_EVENTS = ["concave", "convex", "concave", "concave", "concave", "concave", "concave", "convex", "concave"]
PLACES = [(0.52, 0.95), (2.48, 0.87), (2.66, 2.12), (2.97, 2.07), (2.90, 0.48), (0.46, 0.48)]


def map_run_landmarks():
    return [(*PLACES[i % 6], kind, str(i)) for i, kind in enumerate(NODE_EVENTS)]


def write_map(run_dir, n):
    nodes = [Node(type=1, next=(i + 1) % n, distance_to_next=50, previous=(i - 1) % n,
                  distance_to_previous=50) for i in range(n)]
    (run_dir / "location.map").write_bytes(location_map_bytes(n, nodes))


def pixels(png, colour):
    rgb = tuple(int(colour[i:i + 2], 16) for i in (1, 3, 5))
    return int(np.all(np.asarray(Image.open(png).convert("RGB")) == rgb, axis=-1).sum())


def test_each_map_node_is_labelled_once_with_its_location_map_number(tmp_path):
    write_map(tmp_path, 6)
    assert map_node_count(tmp_path) == 6
    rows = [(0.0, 0.46, 0.41, 90.0, "follow_left_wall"), (1.0, 0.5, 0.9, 90.0, "concave_corner")]
    drawn = plot_trajectory(load_room("thesis-fig81"), rows, tmp_path / "trajectory.png",
                            landmarks=map_run_landmarks(), map_nodes=map_node_count(tmp_path))
    assert drawn["node_labels"] == ["0 concave", "1 convex", "2 concave", "3 concave", "4 concave",
                                    "5 concave"]
    legend = drawn["legend"]
    assert {"concave node", "convex node", "node met again (map closed)",
            "nodes numbered 0.. as location.map"} <= set(legend)
    assert len(legend) == len(set(legend))


def test_without_a_closed_map_every_node_event_is_its_own_node(tmp_path):
    assert map_node_count(tmp_path) is None
    drawn = plot_trajectory(load_room("thesis-fig81"), [(0.0, 0.46, 0.41, 90.0, "none")],
                            tmp_path / "t.png", landmarks=map_run_landmarks()[:4])
    assert drawn["node_labels"] == ["0 concave", "1 convex", "2 concave", "3 concave"]


def test_a_behaviour_has_the_same_colour_in_every_run(tmp_path):
    room = load_room("thesis-fig81")
    fuzzy_only = [(0.0, 0.5, 0.5, 0.0, "fuzzy"), (1.0, 1.5, 0.5, 0.0, "fuzzy")]
    wall_first = [(0.0, 0.5, 0.5, 0.0, "follow_left_wall"), (1.0, 1.5, 0.5, 0.0, "follow_left_wall"),
                  (2.0, 2.5, 0.5, 0.0, "fuzzy"), (3.0, 2.5, 1.0, 0.0, "fuzzy")]
    a = plot_trajectory(room, fuzzy_only, tmp_path / "a.png")
    b = plot_trajectory(room, wall_first, tmp_path / "b.png")
    assert a["behaviour_colours"] == {"fuzzy": BEHAVIOUR_COLOUR["fuzzy"]}
    assert b["behaviour_colours"] == {"follow_left_wall": BEHAVIOUR_COLOUR["follow_left_wall"],
                                      "fuzzy": BEHAVIOUR_COLOUR["fuzzy"]}
    for png in ("a.png", "b.png"):                  # the pixels carry it too
        assert pixels(tmp_path / png, BEHAVIOUR_COLOUR["fuzzy"]) > 50
    assert pixels(tmp_path / "a.png", BEHAVIOUR_COLOUR["follow_left_wall"]) == 0


def test_the_colour_table_covers_every_arbitrator_layer_with_distinct_colours():
    names = {name for name, _, _ in LAYERS} | {"fuzzy", "none"}
    assert set(BEHAVIOUR_COLOUR) == names
    assert len(set(BEHAVIOUR_COLOUR.values())) == len(BEHAVIOUR_COLOUR)


# ---- fuzzy decision plots -------------------------------------------------------------------

def fused_legend(d, applied=None):
    ax = fuzzy_plot.decision_figure(d, applied=applied).axes[2]
    applied_x = [ln.get_xdata()[0] for ln in ax.lines if ln.get_gid() == "applied"]
    return [t.get_text() for t in ax.get_legend().get_texts()], applied_x


def blocked_ahead(**kw):
    return fuzzy.decide(10.0, {**{n: 255.0 for n in fuzzy.DIRECTION_CENTRES}, "Forward": 10.0}, **kw)


def test_a_held_area_is_labelled_held_not_largest():
    held = blocked_ahead(prefer=-30.0, hold=0.3)
    assert "cla-hold" in held.flags and held.angles["CLA"] < 0    # the smaller, left area kept
    labels, _ = fused_legend(held)
    assert "held area (cla-hold, not the largest)" in labels and "largest area" not in labels
    plain, _ = fused_legend(blocked_ahead())
    assert "largest area" in plain


def test_the_applied_steering_is_marked(tmp_path):
    d = blocked_ahead(prefer=-30.0, hold=0.3)
    labels, xs = fused_legend(d, applied=-20.5)      # e.g. CLA plus a keep-off bias
    assert xs == [pytest.approx(-20.5)] and "applied -20.5 deg" in labels
    assert fused_legend(d)[1] == []                  # not given: not drawn
    png = fuzzy_plot.plot_decision(d, str(tmp_path / "d.png"), applied=-20.5)
    assert Image.open(png).size == (560, 560)
