"""Rooms: the TOML room files of INTERFACES.md §3, loaded and checked.

A room is walls (polylines of faces, each with a material), solid obstacles (circles, boxes), lamps,
hand-torch events, the robot's start pose and an optional target. Lengths are metres unless the file
says `units = "in"`; angles are degrees, 0 = +x, counter-clockwise positive. Doors are gaps between
wall polylines.

Supported: shipped room names (`world/rooms/<name>.toml`) or a path; every key checked; a bad file
(not readable, not UTF-8, not TOML, a wrong type, a number that is not finite or not in range)
raises `RoomError` with one line naming the file, the key and what is wrong or the accepted range.
Physical bounds, in metres after `units`: every coordinate within +-COORD_LIMIT_M, the walls within
ROOM_SIZE_MAX_M (a room larger than a building is refused), every wall face, radius and box side
at least SIZE_MIN_M (1 mm) and at most ROOM_SIZE_MAX_M, headings and angles within +-360 deg,
lamp intensities 0..INTENSITY_MAX, torch times 0..1e6 s.
Not modelled: curved walls, wall height, floor features.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOMS_DIR = Path(__file__).with_name("rooms")
MATERIALS = ("smooth", "rough", "absorbent")
DEFAULT_MATERIAL = "rough"      # the thesis's walls (painted plaster, boards); INTERFACES §3
INCH = 0.0254
ROBOT_RADIUS_M = 0.15          # the 30 cm base plate (thesis 3.2)
COORD_LIMIT_M = 1000.0         # |x|, |y| of any point: far beyond any room, far below overflow
ROOM_SIZE_MAX_M = 100.0        # width and depth of the walls' bounding box: a building
SIZE_MIN_M = 0.001             # a wall face, a radius, a box side: 1 mm (a box of 1e-200 is no box)
ANGLE_LIMIT_DEG = 360.0
INTENSITY_MAX = 1000.0         # lamp intensity (1.0 = lamp_lux_at_1m)
TIME_MAX_S = 1e6               # torch `at` and `duration`: UNTIL's bound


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
    if not path.suffix and not _exists(path):
        path = ROOMS_DIR / f"{name_or_path}.toml"
    if not _exists(path, file=True):
        raise RoomError(f"{name_or_path}: ROOM: not a shipped room ({', '.join(shipped_rooms())}) "
                        f"nor a readable file")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise RoomError(f"{path}: (file): cannot be read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise RoomError(f"{path}: (file): not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RoomError(f"{path}: (file): not valid TOML: {exc}") from None
    except RecursionError:
        raise RoomError(f"{path}: (file): not valid TOML: nested too deeply") from None
    return _Parser(str(path), data).room()


def _exists(path: Path, file: bool = False) -> bool:
    """exists() / is_file() without the exceptions of a name too long or holding a NUL."""
    try:
        return path.is_file() if file else path.exists()
    except (OSError, ValueError):
        return False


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

    def number(self, v, key: str, lo: float, hi: float, unit: str = "", positive: bool = False) -> float:
        """A finite number in [lo, hi] (in the file's units; `positive`: lo excluded)."""
        rng = f"{'(' if positive else '['}{lo:g}, {hi:g}]{' ' + unit if unit else ''}"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"must be a finite number in {rng}, got {_shown(v)}")
        try:
            f = float(v)
        except OverflowError:                    # a TOML integer beyond any float
            self.fail(key, f"must be a finite number in {rng}, got an integer of {len(str(abs(v)))} digits")
        if not math.isfinite(f) or not lo <= f <= hi or (positive and f == lo):
            self.fail(key, f"must be a finite number in {rng}, got {_shown(v)}")
        return f

    def unit(self, metres: str) -> str:
        return f"in ({metres} m)" if self.scale != 1.0 else "m"

    def length(self, v, key: str) -> float:
        """A size: SIZE_MIN_M..ROOM_SIZE_MAX_M metres, given in the file's units."""
        return self.number(v, key, SIZE_MIN_M / self.scale, ROOM_SIZE_MAX_M / self.scale,
                           self.unit(f"{SIZE_MIN_M:g}..{ROOM_SIZE_MAX_M:g}")) * self.scale

    def coord(self, v, key: str) -> float:
        lim = COORD_LIMIT_M / self.scale
        return self.number(v, key, -lim, lim, self.unit(f"+-{COORD_LIMIT_M:g}")) * self.scale

    def angle(self, v, key: str) -> float:
        return self.number(v, key, -ANGLE_LIMIT_DEG, ANGLE_LIMIT_DEG, "deg")

    def point(self, v, key: str) -> tuple[float, float]:
        if not isinstance(v, list) or len(v) != 2:
            self.fail(key, f"must be [x, y], got {_shown(v)}")
        return (self.coord(v[0], key), self.coord(v[1], key))

    def material(self, table: dict, key: str) -> str:
        m = table.get("material", DEFAULT_MATERIAL)
        if m not in MATERIALS:
            self.fail(key, f"unknown material {_shown(m)} (expected one of {', '.join(MATERIALS)})")
        return m

    def string(self, v, key: str) -> str:
        if not isinstance(v, str):
            self.fail(key, f"must be a string, got {_shown(v)}")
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
            self.fail("units", f"must be \"m\" or \"in\", got {_shown(units)}")
        self.scale = INCH if units == "in" else 1.0
        walls, polylines = self.walls()
        obstacles = [self.obstacle(t, i) for i, t in enumerate(self.array_of_tables("obstacle"))]
        lights = [self.lamp(t, i) for i, t in enumerate(self.array_of_tables("light"))]
        torches = [self.torch(t, i) for i, t in enumerate(self.array_of_tables("torch"))]
        start = self.start()
        target = self.target()
        xs = [p[0] for w in walls for p in (w.a, w.b)]
        ys = [p[1] for w in walls for p in (w.a, w.b)]
        if max(xs) - min(xs) > ROOM_SIZE_MAX_M or max(ys) - min(ys) > ROOM_SIZE_MAX_M:
            self.fail("wall", f"the walls span {max(xs) - min(xs):.6g} x {max(ys) - min(ys):.6g} m; "
                      f"a room must fit in {ROOM_SIZE_MAX_M:g} x {ROOM_SIZE_MAX_M:g} m")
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
                self.fail(f"{key}.closed", f"must be true or false, got {_shown(closed)}")
            mat = self.material(t, f"{key}.material")
            ring = pts + [pts[0]] if closed and len(pts) > 2 else pts
            for j in range(len(ring) - 1):
                gap = math.dist(ring[j], ring[j + 1])
                if gap < 1e-6:
                    self.fail(f"{key}.points[{(j + 1) % len(pts)}]", "repeats the previous point (zero-length wall)")
                if gap < SIZE_MIN_M:
                    self.fail(f"{key}.points[{(j + 1) % len(pts)}]", f"is {gap:.3g} m from the previous point: "
                              f"a wall face must be {SIZE_MIN_M:g}..{ROOM_SIZE_MAX_M:g} m long")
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
            r = self.length(t["radius"], f"{key}.radius")
            return Obstacle("circle", centre, mat, radius=r, source=key)
        if shape == "box":
            if "size" not in t:
                self.fail(f"{key}.size", "missing (a box needs size = [width, depth])")
            size = t["size"]
            if not isinstance(size, list) or len(size) != 2:
                self.fail(f"{key}.size", f"must be [width, depth], got {_shown(size)}")
            w, dpt = (self.length(v, f"{key}.size") for v in size)
            ang = self.angle(t.get("angle", 0.0), f"{key}.angle")
            return Obstacle("box", centre, mat, size=(w, dpt), angle=ang, source=key)
        self.fail(f"{key}.shape", f"unknown shape {_shown(shape)} (expected \"circle\" or \"box\")")

    def lamp(self, t, i: int) -> Lamp:
        key = f"light[{i}]"
        self.keys(t, {"position", "intensity"}, key, required=("position",))
        return Lamp(self.point(t["position"], f"{key}.position"),
                    self.number(t.get("intensity", 1.0), f"{key}.intensity", 0.0, INTENSITY_MAX))

    def torch(self, t, i: int) -> Torch:
        key = f"torch[{i}]"
        self.keys(t, {"at", "duration", "side"}, key, required=("at", "side"))
        side = t["side"]
        if side not in ("left", "right"):
            self.fail(f"{key}.side", f"must be \"left\" or \"right\", got {_shown(side)}")
        return Torch(self.number(t["at"], f"{key}.at", 0.0, TIME_MAX_S, "s"),
                     self.number(t.get("duration", 3.0), f"{key}.duration", 0.0, TIME_MAX_S, "s",
                                 positive=True), side)

    def start(self) -> tuple[float, float, float]:
        robot = self.data["robot"]
        self.keys(robot, {"start"}, "robot", required=("start",))
        s = robot["start"]
        if not isinstance(s, list) or len(s) != 3:
            self.fail("robot.start", f"must be [x, y, heading_deg], got {_shown(s)}")
        x, y = self.point(s[:2], "robot.start")
        return (x, y, self.angle(s[2], "robot.start"))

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


def _shown(v) -> str:
    """A value as quoted in a message: repr, cut at 60 characters (one short line)."""
    r = repr(v)
    return r if len(r) <= 60 else r[:60] + "..."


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
    if not _on_floor(room, x, y):
        return f"{at} is not on the floor (outside the room's walls or inside a closed wall)"
    return None


def target_problem(room: Room, x: float, y: float) -> str | None:
    """Why no robot can come near the point (x, y) (a fuzzy target), or None: it lies inside an
    obstacle, or off the floor farther than the robot's radius from every wall (a target on a
    wall or just behind it is left to the mission: the robot stops beside it)."""
    at = f"the point ({x:.3f}, {y:.3f})"
    for ob in room.obstacles:
        if (math.dist((x, y), ob.centre) < ob.radius if ob.shape == "circle"
                else _inside((x, y), ob.corners())):
            return f"{at} is inside {ob.source}"
    if any(_point_segment_distance((x, y), w.a, w.b) < ROBOT_RADIUS_M for w in room.segments()):
        return None
    if not _on_floor(room, x, y):
        return f"{at} is not on the floor (outside the room's walls or inside a closed wall)"
    return None


def _on_floor(room: Room, x: float, y: float) -> bool:
    """Inside the closed outer wall and outside any closed wall within it (even-odd)."""
    rings = [p["points"] for p in room.polylines if p["closed"] and len(p["points"]) > 2]
    bounded = any(_bbox(r) == tuple(room.bounds) for r in rings)     # a closed outer wall
    return sum(_inside((x, y), r) for r in rings) % 2 == bounded     # pillars inside it: even-odd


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
