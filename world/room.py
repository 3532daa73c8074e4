"""Rooms: the TOML room files of INTERFACES.md §3, loaded and checked.

A room is walls (polylines of faces, each with a material), solid obstacles (circles, boxes), lamps,
hand-torch events, the robot's start pose and an optional target. Lengths are metres unless the file
says `units = "in"`; angles are degrees, 0 = +x, counter-clockwise positive. Doors are gaps between
wall polylines.

Supported: shipped room names (`world/rooms/<name>.toml`) or a path; every key checked; a bad file
raises `RoomError` with one line naming the file, the key and what is wrong.
Not modelled: curved walls, wall height, floor features.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOMS_DIR = Path(__file__).with_name("rooms")
MATERIALS = ("smooth", "rough", "absorbent")
INCH = 0.0254
ROBOT_RADIUS_M = 0.15          # the 30 cm base plate (thesis 3.2)


class RoomError(Exception):
    """A room file mistake: `<file>: <key>: <what is wrong>`."""


@dataclass(frozen=True)
class Wall:
    """One straight wall face from a to b (metres)."""
    a: tuple[float, float]
    b: tuple[float, float]
    material: str
    source: str                  # e.g. "wall[0]" or "obstacle[1]" (for events and plots)


@dataclass(frozen=True)
class Obstacle:
    shape: str                   # "circle" | "box"
    centre: tuple[float, float]
    material: str
    radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0
    source: str = ""

    def corners(self) -> list[tuple[float, float]]:
        """A box's corners, counter-clockwise (empty for a circle)."""
        if self.shape != "box":
            return []
        hw, hd = self.size[0] / 2, self.size[1] / 2
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        return [(self.centre[0] + x * c - y * s, self.centre[1] + x * s + y * c)
                for x, y in ((-hw, -hd), (hw, -hd), (hw, hd), (-hw, hd))]

    def faces(self) -> list[Wall]:
        pts = self.corners()
        return [Wall(pts[i], pts[(i + 1) % 4], self.material, self.source) for i in range(len(pts))]


@dataclass(frozen=True)
class Lamp:
    position: tuple[float, float]
    intensity: float


@dataclass(frozen=True)
class Torch:
    at: float                    # virtual seconds
    duration: float
    side: str                    # "left" | "right"


@dataclass
class Room:
    name: str
    description: str
    walls: list[Wall]
    obstacles: list[Obstacle]
    lights: list[Lamp]
    torches: list[Torch]
    start: tuple[float, float, float]
    target: tuple[float, float] | None
    bounds: tuple[float, float, float, float]      # xmin, ymin, xmax, ymax
    path: str = ""
    polylines: list[dict] = field(default_factory=list)

    def segments(self) -> list[Wall]:
        """Every solid face: walls, then box faces (circles are not segments)."""
        out = list(self.walls)
        for ob in self.obstacles:
            out.extend(ob.faces())
        return out

    def to_dict(self) -> dict:
        return {
            "name": self.name, "description": self.description, "path": self.path,
            "walls": [{"a": list(w.a), "b": list(w.b), "material": w.material, "source": w.source}
                      for w in self.walls],
            "obstacles": [{"shape": o.shape, "centre": list(o.centre), "radius": o.radius,
                           "size": list(o.size), "angle": o.angle, "material": o.material,
                           "corners": [list(p) for p in o.corners()]} for o in self.obstacles],
            "lights": [{"position": list(l.position), "intensity": l.intensity} for l in self.lights],
            "torches": [{"at": t.at, "duration": t.duration, "side": t.side} for t in self.torches],
            "start": list(self.start), "target": list(self.target) if self.target else None,
            "bounds": list(self.bounds),
        }


# ------------------------------------------------------------------------------------ loading
def shipped_rooms() -> list[str]:
    return sorted(p.stem for p in ROOMS_DIR.glob("*.toml"))


def load_room(name_or_path: str) -> Room:
    """A shipped room by name (`thesis-fig81`) or a room file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = ROOMS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise RoomError(f"{name_or_path}: ROOM: not a shipped room ({', '.join(shipped_rooms())}) "
                        f"nor a readable file")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise RoomError(f"{path}: (file): not valid TOML: {exc}") from None
    return _Parser(str(path), data).room()


class _Parser:
    TOP = {"name", "description", "units", "robot", "wall", "obstacle", "light", "torch", "target"}

    def __init__(self, path: str, data: dict):
        self.path, self.data = path, data
        self.scale = 1.0

    def fail(self, key: str, what: str):
        raise RoomError(f"{self.path}: {key}: {what}")

    # -- primitive checks
    def keys(self, table, allowed: set, where: str, required: tuple = ()) -> None:
        if not isinstance(table, dict):
            self.fail(where, "must be a table")
        for k in table:
            if k not in allowed:
                self.fail(f"{where}.{k}" if where else k, f"unknown key (expected one of {sorted(allowed)})")
        for k in required:
            if k not in table:
                self.fail(f"{where}.{k}" if where else k, "missing")

    def number(self, v, key: str, positive: bool = False, nonneg: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(key, f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            self.fail(key, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            self.fail(key, f"must be >= 0, got {v!r}")
        return float(v)

    def point(self, v, key: str) -> tuple[float, float]:
        if not isinstance(v, list) or len(v) != 2:
            self.fail(key, f"must be [x, y], got {v!r}")
        return (self.number(v[0], key) * self.scale, self.number(v[1], key) * self.scale)

    def material(self, table: dict, key: str) -> str:
        m = table.get("material", "smooth")
        if m not in MATERIALS:
            self.fail(key, f"unknown material {m!r} (expected one of {', '.join(MATERIALS)})")
        return m

    def string(self, v, key: str) -> str:
        if not isinstance(v, str):
            self.fail(key, f"must be a string, got {v!r}")
        return v

    def array_of_tables(self, key: str) -> list:
        v = self.data.get(key, [])
        if not isinstance(v, list):
            self.fail(key, f"must be an array of tables ([[{key}]])")
        return v

    # -- sections
    def room(self) -> Room:
        d = self.data
        self.keys(d, self.TOP, "", required=("name", "wall", "robot"))
        units = d.get("units", "m")
        if units not in ("m", "in"):
            self.fail("units", f"must be \"m\" or \"in\", got {units!r}")
        self.scale = INCH if units == "in" else 1.0
        walls, polylines = self.walls()
        obstacles = [self.obstacle(t, i) for i, t in enumerate(self.array_of_tables("obstacle"))]
        lights = [self.lamp(t, i) for i, t in enumerate(self.array_of_tables("light"))]
        torches = [self.torch(t, i) for i, t in enumerate(self.array_of_tables("torch"))]
        start = self.start()
        target = self.target()
        xs = [p[0] for w in walls for p in (w.a, w.b)]
        ys = [p[1] for w in walls for p in (w.a, w.b)]
        room = Room(self.string(d["name"], "name"), self.string(d.get("description", ""), "description"),
                    walls, obstacles, lights, torches, start, target,
                    (min(xs), min(ys), max(xs), max(ys)), self.path, polylines)
        self.check_start(room)
        return room

    def walls(self) -> tuple[list[Wall], list[dict]]:
        tables = self.array_of_tables("wall")
        if not tables:
            self.fail("wall", "a room needs at least one [[wall]]")
        walls, polylines = [], []
        for i, t in enumerate(tables):
            key = f"wall[{i}]"
            self.keys(t, {"points", "closed", "material"}, key, required=("points",))
            pts = t["points"]
            if not isinstance(pts, list) or len(pts) < 2:
                self.fail(f"{key}.points", "needs at least two [x, y] points")
            pts = [self.point(p, f"{key}.points[{j}]") for j, p in enumerate(pts)]
            closed = t.get("closed", False)
            if not isinstance(closed, bool):
                self.fail(f"{key}.closed", f"must be true or false, got {closed!r}")
            mat = self.material(t, f"{key}.material")
            ring = pts + [pts[0]] if closed and len(pts) > 2 else pts
            for j in range(len(ring) - 1):
                if math.dist(ring[j], ring[j + 1]) < 1e-6:
                    self.fail(f"{key}.points[{j + 1}]", "repeats the previous point (zero-length wall)")
                walls.append(Wall(ring[j], ring[j + 1], mat, key))
            polylines.append({"points": pts, "closed": closed, "material": mat})
        return walls, polylines

    def obstacle(self, t, i: int) -> Obstacle:
        key = f"obstacle[{i}]"
        self.keys(t, {"shape", "centre", "radius", "size", "angle", "material"}, key,
                  required=("shape", "centre"))
        shape = t["shape"]
        centre = self.point(t["centre"], f"{key}.centre")
        mat = self.material(t, f"{key}.material")
        if shape == "circle":
            if "radius" not in t:
                self.fail(f"{key}.radius", "missing (a circle needs a radius)")
            r = self.number(t["radius"], f"{key}.radius", positive=True) * self.scale
            return Obstacle("circle", centre, mat, radius=r, source=key)
        if shape == "box":
            if "size" not in t:
                self.fail(f"{key}.size", "missing (a box needs size = [width, depth])")
            w, dpt = self.point(t["size"], f"{key}.size")
            if w <= 0 or dpt <= 0:
                self.fail(f"{key}.size", "width and depth must be > 0")
            ang = self.number(t.get("angle", 0.0), f"{key}.angle")
            return Obstacle("box", centre, mat, size=(w, dpt), angle=ang, source=key)
        self.fail(f"{key}.shape", f"unknown shape {shape!r} (expected \"circle\" or \"box\")")

    def lamp(self, t, i: int) -> Lamp:
        key = f"light[{i}]"
        self.keys(t, {"position", "intensity"}, key, required=("position",))
        return Lamp(self.point(t["position"], f"{key}.position"),
                    self.number(t.get("intensity", 1.0), f"{key}.intensity", nonneg=True))

    def torch(self, t, i: int) -> Torch:
        key = f"torch[{i}]"
        self.keys(t, {"at", "duration", "side"}, key, required=("at", "side"))
        side = t["side"]
        if side not in ("left", "right"):
            self.fail(f"{key}.side", f"must be \"left\" or \"right\", got {side!r}")
        return Torch(self.number(t["at"], f"{key}.at", nonneg=True),
                     self.number(t.get("duration", 3.0), f"{key}.duration", positive=True), side)

    def start(self) -> tuple[float, float, float]:
        robot = self.data["robot"]
        self.keys(robot, {"start"}, "robot", required=("start",))
        s = robot["start"]
        if not isinstance(s, list) or len(s) != 3:
            self.fail("robot.start", f"must be [x, y, heading_deg], got {s!r}")
        x, y = self.point(s[:2], "robot.start")
        return (x, y, self.number(s[2], "robot.start"))

    def target(self) -> tuple[float, float] | None:
        if "target" not in self.data:
            return None
        t = self.data["target"]
        self.keys(t, {"position"}, "target", required=("position",))
        return self.point(t["position"], "target.position")

    def check_start(self, room: Room) -> None:
        problem = pose_problem(room, room.start[0], room.start[1])
        if problem:
            self.fail("robot.start", problem)


def pose_problem(room: Room, x: float, y: float) -> str | None:
    """Why the robot (radius ROBOT_RADIUS_M) cannot stand at (x, y), or None: it overlaps a wall
    or an obstacle, stands inside a box, or is off the floor: outside the closed outer wall, or
    inside a closed wall within it (even-odd over the closed walls)."""
    at = f"the robot (radius {ROBOT_RADIUS_M} m) at ({x:.3f}, {y:.3f})"
    for w in room.segments():
        if _point_segment_distance((x, y), w.a, w.b) < ROBOT_RADIUS_M:
            return f"{at} overlaps {w.source}"
    for ob in room.obstacles:
        if ob.shape == "circle" and math.dist((x, y), ob.centre) < ob.radius + ROBOT_RADIUS_M:
            return f"{at} overlaps {ob.source}"
        if ob.shape == "box" and _inside((x, y), ob.corners()):
            return f"{at} is inside {ob.source}"
    rings = [p["points"] for p in room.polylines if p["closed"] and len(p["points"]) > 2]
    bounded = any(_bbox(r) == tuple(room.bounds) for r in rings)     # a closed outer wall
    if sum(_inside((x, y), r) for r in rings) % 2 != bounded:        # pillars inside it: even-odd
        return f"{at} is not on the floor (outside the room's walls or inside a closed wall)"
    return None


def _bbox(ring) -> tuple[float, float, float, float]:
    xs, ys = [p[0] for p in ring], [p[1] for p in ring]
    return min(xs), min(ys), max(xs), max(ys)


def _inside(p, ring) -> bool:
    """Even-odd rule: is point p inside the polygon ring?"""
    x, y = p
    inside = False
    for (ax, ay), (bx, by) in zip(ring, ring[1:] + ring[:1]):
        if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


def _point_segment_distance(p, a, b) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    t = max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)
