"""Ground truth for the rooms whose landmark sequence the thesis published (robot.md §9).

`edges_in` are the rebuilt rooms' wall-face lengths (world/rooms/README.md explains the
reconstruction); `thesis` is the node table the real robot produced. Both start at landmark 1.
"""
from __future__ import annotations

TYPES_L_ROOM = ["concave", "convex", "concave", "concave", "concave", "concave"]

GROUND_TRUTH = {
    "thesis-fig81": {"types": TYPES_L_ROOM, "edges_in": [79, 46, 56, 102, 135, 56],
                     "thesis_distances_in": [77, 37, 59, 105, 138, 59], "figure": "Fig. 81 (6.3.3)"},
    "thesis-fig50": {"types": TYPES_L_ROOM, "edges_in": [50, 48, 42, 93, 92, 45],
                     "thesis_distances_in": [50, 48, 45, 96, 95, 48], "figure": "Fig. 50 (4.4.5)"},
}


def comparison_rows(room_name: str, nodes: list[dict]) -> list[tuple]:
    """(node, robot type, robot distance_to_next, thesis type, thesis distance, true edge) rows;
    nodes numbered from 0 as location.map, summary.json and trajectory.png (the thesis's
    landmark 1 is node 0)."""
    truth = GROUND_TRUTH.get(room_name)
    rows = []
    for i in range(max(len(nodes), len(truth["types"]) if truth else 0)):
        n = nodes[i] if i < len(nodes) else {}
        t = (truth["types"][i], truth["thesis_distances_in"][i], truth["edges_in"][i]) \
            if truth and i < len(truth["types"]) else ("", "", "")
        rows.append((i, n.get("type", ""), n.get("distance_to_next", ""), *t))
    return rows
