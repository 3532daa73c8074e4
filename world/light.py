"""Light on the robot's two LDRs, and the divider voltages the ADC0808 reads (thesis 3.9, 6.2.3).

Each LDR sits on top of the robot pointing forwards, in series with a fixed resistor across 5 V;
the ADC reads the voltage across the fixed resistor, so more light -> lower LDR resistance ->
higher voltage -> higher count (as Follow_Light expects, robot.md §7).
  illuminance  ambient + lamps (intensity * lux_at_1m / d^2, times the LDR's directional response
               cos^n of the angle off its axis, zero when a wall is in the way) + an active torch,
               shone straight into one LDR (with a little spill into the other)
  LDR          R = r10 * (E / 10 lux)^-gamma, at most r_dark (a CdS cell: a few kohm in bright light,
               megohms in the dark, thesis 3.9)
Supported: lamps, torches in virtual-time windows, wall shadowing. Not modelled: LDR response
time, reflections off walls, colour.
"""
from __future__ import annotations

import math

DEFAULTS = {
    "ldr_supply_v": 5.0,
    "ldr_fixed_ohm": 10_000.0,
    "ldr_r10_ohm": 20_000.0,       # at 10 lux
    "ldr_gamma": 0.7,
    "ldr_dark_ohm": 2_000_000.0,
    "ldr_ambient_lux": 20.0,
    "ldr_lateral_m": 0.06,         # LDRs +-6 cm either side of the centre line, at the front
    "ldr_forward_m": 0.10,
    "ldr_toe_deg": 20.0,           # each axis turned 20 deg outwards
    "ldr_cos_power": 2.0,
    "lamp_lux_at_1m": 150.0,       # a lamp of intensity 1.0
    "torch_lux": 2000.0,
    "torch_spill": 0.01,           # share of the torch reaching the other LDR
}


def ldr_ohms(lux: float, cfg: dict) -> float:
    lux = max(lux, 1e-6)
    return min(cfg["ldr_dark_ohm"], cfg["ldr_r10_ohm"] * (lux / 10.0) ** -cfg["ldr_gamma"])


def divider_volts(lux: float, cfg: dict) -> float:
    r = ldr_ohms(lux, cfg)
    return cfg["ldr_supply_v"] * cfg["ldr_fixed_ohm"] / (cfg["ldr_fixed_ohm"] + r)


class LightField:
    """Lamps, torches and walls of a room, as the two LDRs see them."""

    def __init__(self, room, cfg: dict):
        self.cfg = cfg
        self.lamps = list(room.lights)
        self.torches = list(room.torches)
        self.walls = [(w.a, w.b) for w in room.segments()]

    def torch_on(self, t_s: float) -> dict[str, bool]:
        on = {"left": False, "right": False}
        for t in self.torches:
            if t.at <= t_s < t.at + t.duration:
                on[t.side] = True
        return on

    def torch_edges(self) -> list[float]:
        """The times (s) at which `torch_on` can change: each window's start and end, as it compares."""
        return sorted({t.at for t in self.torches} | {t.at + t.duration for t in self.torches})

    def lux(self, pose: tuple[float, float, float], t_s: float) -> tuple[float, float]:
        x, y, heading = pose
        th = math.radians(heading)
        c, s = math.cos(th), math.sin(th)
        cfg = self.cfg
        torch = self.torch_on(t_s)
        out = []
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            lx = x + cfg["ldr_forward_m"] * c - sgn * cfg["ldr_lateral_m"] * s
            ly = y + cfg["ldr_forward_m"] * s + sgn * cfg["ldr_lateral_m"] * c
            axis = th + sgn * math.radians(cfg["ldr_toe_deg"])
            e = cfg["ldr_ambient_lux"]
            for lamp in self.lamps:
                e += self._lamp(lamp, lx, ly, axis)
            other = "right" if side == "left" else "left"
            if torch[side]:
                e += cfg["torch_lux"]
            if torch[other]:
                e += cfg["torch_lux"] * cfg["torch_spill"]
            out.append(e)
        return out[0], out[1]

    def _lamp(self, lamp, lx: float, ly: float, axis: float) -> float:
        dx, dy = lamp.position[0] - lx, lamp.position[1] - ly
        d2 = dx * dx + dy * dy
        if d2 < 1e-6:
            return 0.0
        cosang = (dx * math.cos(axis) + dy * math.sin(axis)) / math.sqrt(d2)
        if cosang <= 0 or self._shadowed((lx, ly), lamp.position):
            return 0.0
        return lamp.intensity * self.cfg["lamp_lux_at_1m"] / d2 * cosang ** self.cfg["ldr_cos_power"]

    def _shadowed(self, p, q) -> bool:
        for a, b in self.walls:
            if _segments_cross(p, q, a, b):
                return True
        return False

    def volts(self, pose, t_s: float) -> tuple[float, float]:
        left, right = self.lux(pose, t_s)
        return divider_volts(left, self.cfg), divider_volts(right, self.cfg)


def _segments_cross(p, q, a, b) -> bool:
    def orient(o, u, v):
        return (u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0])
    d1, d2 = orient(a, b, p), orient(a, b, q)
    d3, d4 = orient(p, q, a), orient(p, q, b)
    return d1 * d2 < 0 and d3 * d4 < 0
