"""A run's configuration: the `make sim` variables, validated once, with one clear error each.

Bad input raises `ConfigError` (the launcher prints its one line and exits 2).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from wire.sched import MS, S


class ConfigError(Exception):
    """A bad variable or file given by the user."""


@dataclass(frozen=True)
class Mission:
    name: str
    until_s: float            # the mission's own time limit
    ends_itself: bool         # the controller reports success or failure before the limit
    tasks: str                # one line for the README / --help


MISSIONS = {
    "cruise":   Mission("cruise", 30.0, False, "Cruise alone: straight ahead (6.2.1)"),
    "wander":   Mission("wander", 120.0, False, "Cruise + Obstacle_Avoidance (6.2.2); fails on a collision"),
    "light":    Mission("light", 60.0, False, "wander + Follow_Light (6.2.3)"),
    "edge":     Mission("edge", 120.0, False, "Search_For_Wall + edge following, corners, doors (6.3.1-6.3.4)"),
    "map":      Mission("map", 900.0, True, "edge following + Mapping until the map closes (6.3.3)"),
    "navigate": Mission("navigate", 900.0, True, "localise on a map, drive to DEST, stop (6.3.5)"),
    "fuzzy":    Mission("fuzzy", 300.0, True, "the chapter 5 fuzzy navigator to TARGET"),
}
DEFAULT_MISSION = "map"


@dataclass
class RunConfig:
    mission: str = DEFAULT_MISSION
    room: str = "thesis-fig81"
    seed: int = 1
    until_s: float | None = None          # None: the mission's own limit
    speed: float = 0.0
    out_dir: str = ""
    start: tuple[float, float, float] | None = None
    sensor7: int = 300
    dest: int = 2
    map_path: str | None = None
    target: tuple[float, float] | None = None
    defuzz: str = "CLA"
    faults: str | None = None
    quantum_ns: int = 5 * MS
    trace: bool = True                    # bus.asc, serial.log (bench turns it off)
    vcd: bool = False                     # wires.vcd (VCD=1; with tracing on)
    bus_format: str = "asc"
    extra: dict = field(default_factory=dict)

    @property
    def limit_s(self) -> float:
        return self.until_s if self.until_s is not None else MISSIONS[self.mission].until_s

    @property
    def limit_ns(self) -> int:
        return int(round(self.limit_s * S))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RunConfig":
        d = dict(d)
        for key in ("start", "target"):
            if d.get(key) is not None:
                d[key] = tuple(d[key])
        return cls(**d)


def _number(name: str, text: str, kind=float):
    try:
        return kind(text)
    except ValueError:
        raise ConfigError(f"{name}={text!r}: not a{'n integer' if kind is int else ' number'}") from None


def parse_floats(name: str, text: str, count: int, form: str) -> tuple[float, ...]:
    parts = text.split(",")
    if len(parts) != count:
        raise ConfigError(f"{name}={text!r}: expected {form}")
    return tuple(_number(name, p.strip()) for p in parts)


def _switch(name: str, text: str) -> bool:
    if text not in ("0", "1", "on", "off", "yes", "no"):
        raise ConfigError(f"{name}={text!r}: must be 1 or 0")
    return text in ("1", "on", "yes")


def from_variables(v: dict[str, str | None]) -> RunConfig:
    """Build a RunConfig from the `make sim` variables (strings; empty or None = default)."""
    v = {k: (val if val not in ("", None) else None) for k, val in v.items()}
    cfg = RunConfig()
    if v.get("MISSION"):
        if v["MISSION"] not in MISSIONS:
            raise ConfigError(f"MISSION={v['MISSION']!r}: unknown mission (one of {', '.join(MISSIONS)})")
        cfg.mission = v["MISSION"]
    if v.get("ROOM"):
        cfg.room = v["ROOM"]
    if v.get("SEED"):
        cfg.seed = _number("SEED", v["SEED"], int)
    if v.get("UNTIL"):
        cfg.until_s = _number("UNTIL", v["UNTIL"])
        if cfg.until_s <= 0:
            raise ConfigError(f"UNTIL={v['UNTIL']!r}: must be a positive number of virtual seconds")
    if v.get("SPEED"):
        cfg.speed = _number("SPEED", v["SPEED"])
        if cfg.speed < 0:
            raise ConfigError(f"SPEED={v['SPEED']!r}: must be 0 (as fast as possible) or a positive factor")
    if v.get("START"):
        cfg.start = parse_floats("START", v["START"], 3, "x,y,heading_deg (metres, degrees)")
    if v.get("SENSOR7"):
        cfg.sensor7 = _number("SENSOR7", v["SENSOR7"], int)
        if cfg.sensor7 not in (300, 315):
            raise ConfigError(f"SENSOR7={v['SENSOR7']!r}: must be 315 or 300")
    if v.get("DEST"):
        cfg.dest = _number("DEST", v["DEST"], int)
    if v.get("MAP"):
        if not Path(v["MAP"]).is_file():
            raise ConfigError(f"MAP={v['MAP']!r}: no such file")
        cfg.map_path = str(Path(v["MAP"]).resolve())
    if v.get("TARGET"):
        cfg.target = parse_floats("TARGET", v["TARGET"], 2, "x,y (metres)")
    if v.get("DEFUZZ"):
        if v["DEFUZZ"].upper() not in ("MOM", "COA", "CLA"):
            raise ConfigError(f"DEFUZZ={v['DEFUZZ']!r}: must be MOM, COA or CLA")
        cfg.defuzz = v["DEFUZZ"].upper()
    if v.get("FAULTS"):
        from wire.faults import fault_path, load_faults
        load_faults(v["FAULTS"])                  # every mistake in the file, reported now
        cfg.faults = str(fault_path(v["FAULTS"]).resolve())
    if v.get("OUT"):
        cfg.out_dir = v["OUT"]
    if v.get("BUSLOG"):
        if v["BUSLOG"] not in ("asc", "blf", "log", "csv"):
            raise ConfigError(f"BUSLOG={v['BUSLOG']!r}: must be asc, blf, log or csv")
        cfg.bus_format = v["BUSLOG"]
    if v.get("TRACE"):
        cfg.trace = _switch("TRACE", v["TRACE"])
    if v.get("VCD"):
        cfg.vcd = _switch("VCD", v["VCD"])
    return cfg
