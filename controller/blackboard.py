"""The blackboard (thesis 4.2, Fig. 39): the listing's global variables, by their thesis names.

Every behaviour task gets the Blackboard as its `data` and reads and writes these fields, as
the C tasks shared globals. Host hooks (not in the listing) are kept apart at the end:
`report(event)`, `on_packet(t_s, distances)`, `mission_result`, `active_behaviour`,
`navigation`, `map_nodes()`, `fuzzy_navigator` (set by the fuzzy mission, read by the live view). `report` and `on_packet` are plain attributes: the host replaces them.
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.ports import concave, convex, door

TYPE_NAMES = {convex: "convex", concave: "concave", door: "door"}
MOTOR_GROUPS = ("cruise", "avoid", "light", "follow", "concave", "convex", "search", "target")


@dataclass
class Node:
    """struct node_structure (and temp_node_structure): int, int, unsigned long, int, unsigned long."""

    type: int = 0
    next: int = 0
    distance_to_next: int = 0
    previous: int = 0
    distance_to_previous: int = 0


class Blackboard:
    def __init__(self):
        # motor outputs of each behaviour: <group>_{left,right}_motor_{speed,direction}
        for group in MOTOR_GROUPS:
            for side in ("left", "right"):
                setattr(self, f"{group}_{side}_motor_speed", 0)
                setattr(self, f"{group}_{side}_motor_direction", 0)

        self.obstacle_avoidance_behaviour_active = 0
        self.cruise_behaviour_active = 0
        self.light_following_behaviour_active = 0
        self.edge_following_behaviour_active = 0
        self.convex_corner_or_door_behaviour_active = 0
        self.concave_corner_behaviour_active = 0
        self.left_wall_following_behaviour_active = 0
        self.right_wall_following_behaviour_active = 0
        self.search_for_wall_behaviour_active = 0
        self.navigation_behaviour_active = 0

        self.distance = [0] * 20                 # unsigned int distance[20], inches
        self.convex_corner = 0
        self.concave_corner = 0
        self.door_detected = 0

        self.concave_corner_complete = 0
        self.concave_turns = 0                   # not the listing's: corners turned (policy drive_on_concave)
        self.distance_behind = 0
        self.distance_to_start_of_convex_corner_or_door = 0

        self.num_nodes = 0
        self.count = 0
        self.stop = 0
        self.counter = 0
        self.node_type = [0] * 3
        self.node_distance_to_previous = [0] * 3
        self.current_node = -1
        self.locked_onto_left_wall = 0
        self.locked_onto_right_wall = 0
        self.map_exists = 0

        self.node = [Node() for _ in range(100)]
        self.temp_node = [Node() for _ in range(100)]

        # ---- host hooks (not in the listing)
        self.report = self._collect                  # callable(event dict)
        self.on_packet = lambda t_s, distances: None  # every accepted sonar packet
        self.mission_result = None                   # None | (outcome, reason)
        self.navigation = {"localised_at_node": None, "reached_node": None, "success": None}
        self.params: dict = {}
        self.clock = None                            # callable() -> ns; set by program.main
        self.events: list[dict] = []
        self.at_end: list = []                       # outputs drawn when the run ends (plots)
        self._active_behaviour = None
        self.fuzzy_navigator = None                  # the fuzzy mission's navigator (its last decision)

    def _collect(self, event: dict) -> None:
        self.events.append(event)

    def now_s(self) -> float:
        return self.clock() / 1e9 if self.clock else 0.0

    def emit(self, kind: str, **fields) -> None:
        """Report an event stamped with the controller's virtual time."""
        self.report({"t": round(self.now_s(), 9), "kind": kind, **fields})

    def protocol(self, wire: str, what: str, **detail) -> None:
        self.emit("protocol", wire=wire, what=what, **detail)

    @property
    def active_behaviour(self):
        """Name of the behaviour the arbitrator selected; a change is reported."""
        return self._active_behaviour

    @active_behaviour.setter
    def active_behaviour(self, name) -> None:
        if name != self._active_behaviour:
            self._active_behaviour = name
            self.emit("behaviour", behaviour=name)

    def map_nodes(self) -> list[dict]:
        """The map for summary.json (node numbers are the listing's, 0-based)."""
        out = []
        for i in range(max(0, min(self.num_nodes, len(self.node)))):
            n = self.node[i]
            out.append({"node": i, "type": TYPE_NAMES.get(n.type, str(n.type)), "next": n.next,
                        "distance_to_next": n.distance_to_next, "previous": n.previous,
                        "distance_to_previous": n.distance_to_previous})
        return out
