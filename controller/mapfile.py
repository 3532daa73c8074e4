"""Write_Nodes_To_File and the reading of location.map (App. 4; robot.md §8).

nodes.txt: one line per node, `fprintf(fptr, "%s NN=%d NND=%ld PN=%d PND=%ld\n", ...)`.
location.map: `int num_nodes` then num_nodes `struct node_structure` as Borland C for 16-bit DOS
lays them out: int = 2 bytes, unsigned long = 4, little-endian, byte-packed -> 2 + 14 n bytes.
The unsigned long distances are printed with %ld, so a value of 2^31 or more prints negative.

Reading checks the whole file (MapError, a ValueError, with one line): exactly 2 + 14 n bytes,
1..MAX_NODES nodes, each type Convex/Concave/Door, next/previous a node of the map, and each
distance within DISTANCE_LIMIT_IN inches as %ld prints it (a small negative is the listing's
unsigned arithmetic wrapping, and is kept). A file that breaks any of these would crash or
mislead Navigate/Localization (tmp_node[t.next], node[current_node + 1]).
"""
from __future__ import annotations

import struct
from pathlib import Path

from controller.blackboard import Node

TYPES = ("Convex", "Concave", "Door")
MAX_NODES = 99                 # node[100] in the listing; node[current_node + 1] is read unwrapped
DISTANCE_LIMIT_IN = 3937       # 100 m: a room larger than a building is no room


class MapError(ValueError):
    """A location.map that is not one: `location.map: <what is wrong>`."""
NODE_STRUCT = struct.Struct("<hhIhI")
COUNT_STRUCT = struct.Struct("<h")


def _int16(v: int) -> int:
    v &= 0xFFFF
    return v - 0x10000 if v & 0x8000 else v


def _long32(v: int) -> int:
    v &= 0xFFFFFFFF
    return v - 0x100000000 if v & 0x80000000 else v


def nodes_text(num_nodes: int, nodes: list[Node]) -> str:
    lines = []
    for n in nodes[:num_nodes]:
        name = TYPES[n.type] if 0 <= n.type < 3 else f"?{n.type}"
        lines.append(f"{name} NN={_int16(n.next)} NND={_long32(n.distance_to_next)} "
                     f"PN={_int16(n.previous)} PND={_long32(n.distance_to_previous)}\n")
    return "".join(lines)


def location_map_bytes(num_nodes: int, nodes: list[Node]) -> bytes:
    out = [COUNT_STRUCT.pack(_int16(num_nodes))]
    for n in nodes[:num_nodes]:
        out.append(NODE_STRUCT.pack(_int16(n.type), _int16(n.next), n.distance_to_next & 0xFFFFFFFF,
                                    _int16(n.previous), n.distance_to_previous & 0xFFFFFFFF))
    return b"".join(out)


def parse_location_map(data: bytes) -> list[Node]:
    """The nodes of a location.map image; MapError if it is not a closed map of 2 + 14 n bytes."""
    if len(data) < COUNT_STRUCT.size:
        raise MapError("location.map: shorter than its 2-byte node count")
    (num,) = COUNT_STRUCT.unpack_from(data, 0)
    if not 1 <= num <= MAX_NODES:
        raise MapError(f"location.map: node count {num} is not 1..{MAX_NODES}")
    if len(data) != 2 + NODE_STRUCT.size * num:
        raise MapError(f"location.map: node count {num} does not fit {len(data)} bytes "
                       f"(expected 2 + 14 x {num} = {2 + NODE_STRUCT.size * num})")
    nodes = []
    for i in range(num):
        t, nx, dn, pv, dp = NODE_STRUCT.unpack_from(data, 2 + NODE_STRUCT.size * i)
        _check_node(i, num, t, nx, dn, pv, dp)
        nodes.append(Node(type=t, next=nx, distance_to_next=dn, previous=pv, distance_to_previous=dp))
    return nodes


def _check_node(i: int, num: int, t: int, nx: int, dn: int, pv: int, dp: int) -> None:
    where = f"location.map: node {i}"
    if not 0 <= t < len(TYPES):
        raise MapError(f"{where}: type {t} is not 0..2 ({', '.join(TYPES)})")
    for key, link in (("next", nx), ("previous", pv)):
        if not 0 <= link < num:
            raise MapError(f"{where}: {key} {link} is not a node of the map (0..{num - 1})")
    for key, d in (("distance_to_next", dn), ("distance_to_previous", dp)):
        if abs(_long32(d)) > DISTANCE_LIMIT_IN:
            raise MapError(f"{where}: {key} {_long32(d)} in is beyond +-{DISTANCE_LIMIT_IN} in (100 m)")


def read_location_map(path) -> list[Node]:
    with open(path, "rb") as fh:              # no more than the largest map, whatever the file's size
        return parse_location_map(fh.read(2 + NODE_STRUCT.size * MAX_NODES + 1))


def Write_Nodes_To_File(bb) -> list[str]:
    """Write nodes.txt and location.map into params["out_dir"]; returns the paths written (the
    `map-written` event names the files, relative to the run directory)."""
    out_dir = bb.params.get("out_dir")
    if not out_dir:
        bb.emit("map-written", paths=[])
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    txt, bin_ = out / "nodes.txt", out / "location.map"
    txt.write_text(nodes_text(bb.num_nodes, bb.node))
    bin_.write_bytes(location_map_bytes(bb.num_nodes, bb.node))
    bb.emit("map-written", paths=[txt.name, bin_.name])     # in the run directory: the event
    return [str(txt), str(bin_)]                             # must not depend on where it is
