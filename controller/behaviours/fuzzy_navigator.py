"""Fuzzy-logic navigator (thesis chapter 5, 5.3.5) as a MicroC/OS-II-style controller task.

The thesis ran this controller only in simulation (5.3.6, Figs 72-73); here it drives the robot
through the listing's own HCTL-1100 helpers. Each pass: dead-reckon the pose from the encoder
counts, work out the target angle, run `controller.fuzzy.decide` on distance[0..8], turn the crisp
steering angle into left/right integral-velocity commands, log, and stop at the target.

Tasks created by `create_tasks` (priorities as App. 4's #defines, robot.md section 8):
- Acquire_Sonar_Data at 11 (TASK_SONAR_PRIO), data = the blackboard;
- Fuzzy_Navigator at 16 (TASK_TARGET_PRIO: the listing's slot for its point-to-point
  `Goto_Target`, which this behaviour replaces), looping every PERIOD_MS.

Supported: odometry from Read_Actual_Counts (2000 counts/rev, 8.29576 in/rev, track 31.0 in / pi
= 9.87 in, midpoint integration, 24-bit counter wrap); steering to motor velocities; MOM / COA /
CLA selectable (params["defuzz"]); decision log (each pass's readings, set digests, angles,
detour side, wheel velocities) and plots in out_dir/fuzzy/.
Not modelled: the thesis's development tool (5.3.6).

Policies (the thesis leaves them open; occurrences are protocol events, wire "fuzzy", each
reported once when an episode starts):
- "waiting-for-sonar": distance[0..8] all 0 (no packet yet): the robot stands still.
- "sonar-stale": no sonar packet for SONAR_STALE_S (params["sonar_stale_s"]): the readings are
  old, so the robot stands still until packets resume (the board's firmware waits for ever for a
  silent module). The hook is chained behind the host's bb.on_packet by create_tasks; without
  it (bench use) the check is off.
- "no-allowed-direction": the fused set is empty; the robot spins in place towards the least
  disallowed direction (ties: the one nearest the target angle; right if it is 0 or 180).
- "cla-tie": two largest CLA subsets have equal area; the one nearest straight ahead is taken.
- "cla-hold" (CLA; params["cla_hold"], default CLA_HOLD, 0 = off; reported while no detour is
  committed): the subset containing the previous steering direction is kept while its area is
  at least CLA_HOLD times the largest, so CLA does not flip between near-equal subsets as the
  robot turns. Kept next to the detour by measurement: without it obstacles-tight drops from
  9/10 to 8/10 reached, with a collision (seed 1) and seed 6 dithering by the box until 150 s.
- "detour" (params["detour"] = "side", the default, or "off": with cla_hold 0 the thesis's
  plain CLA), CLA only. The hold alone does not commit the robot to a side of a box straight
  ahead: the printed table's +-45 -> +-90 swap makes the kept subset shrink as it turns away
  from the target, the other side's outgrows it and the robot swings back in front of the box.
  So while the way to the target is shut (mu_Disallowed at the target angle DETOUR_LEVEL or
  more, or less than DETOUR_OPEN_M of free path along the arc towards it) the robot keeps to
  one side of the target: CLA on the fused set's half on that side (half_set).
  The side is chosen when the way shuts: away from the nearer flank (diagonal and side readings
  DETOUR_SIDE_MARGIN_IN apart), else the side CLA's own angle lies on; it ends when the way opens.
  "detour-edge": that half is empty (a target 45 deg off desires only 45-135 deg), so the
  steering is the direction on the committed side nearest the target whose mu_Disallowed is
  under DETOUR_LEVEL, the edge of the obstacle's set: the robot follows the obstacle round.
- "keep-off": a side or diagonal reading under KEEP_OFF_IN (params["keep_off_in"]) adds
  KEEP_OFF_GAIN deg per inch short to the steering, away from it. The rules disallow only the
  obstacle's own direction, so CLA may pass a bin 5 in off the side; the board hears nothing
  nearer than 6 in and would then stall.
- Speed (the thesis's rules say nothing about it; 5.3.6 used a simple simulator): forward part
  BASE_VELOCITY * max(0, cos(angle)) * clip((free - STOP_M) / (GO_M - STOP_M), 0, 1), free = how
  far the centre may follow the arc towards the steering angle (swept_arc) before the body's
  strip (+-PATH_HALF_WIDTH_M, params["path_half_width_m"]) meets an obstacle placed by any
  reading (body + reading from the centre across the +-BEAM_HALF_DEG beam; a front reading
  CONTACT_IN or less at the rim: the board reports 6-8 in for an obstacle touching it). An
  obstacle beside the path (a gap) or off it slows nothing; one on it stops the robot at STOP_M
  whatever the fuzzy sets say. No creep: a forward part kept while the robot turns towards a
  face closes the body onto it until an echo falls inside the blanking and the board stalls; a
  turn on the spot sweeps nothing new for the round body. "path-blocked": no forward part with
  the steering under 1 deg; the robot turns on the spot away from the side the blocker lies on.
  Turning part: the wheel-speed difference that turns through the angle in STEER_TIME_S, at most
  +-MAX_TURN (about 35 deg/s, 15 deg per sonar packet, so the readings keep up); the sum is
  clamped to +-MAX_VELOCITY and rounded to whole counts per sample (the HCTL-1100 takes integer
  velocities); both wheels 0 with the angle 1 deg or more: turn on the spot at 1 count/sample.
- "final-approach": within FINAL_APPROACH_M (params["final_approach_m"]) of the target by
  odometry, a reading farther than the target becomes 255 (nothing heard): it lies beyond the
  target and cannot block the way. obstacles-tight's target is 0.4 m from two walls; without
  this every sensor is NEAR there and the robot spins on the spot 0.15 m short of it.
- Target rules: params["fuzzy_rules"] = "as-printed" (default, 5.3.5's table as printed) |
  "consistent" (each term to the same-centred direction, as 5.3.1's example does) | "example".
  A run passes it through RunConfig.extra (wire/fuzzy_compare.py does).
- Arrival: within TARGET_RADIUS_M of the target by odometry; motors stopped, mission_result set.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

from controller import fuzzy

TASK_SONAR_PRIO = 11
TASK_TARGET_PRIO = 16
PERIOD_MS = 50

LEFT, RIGHT = 1, 0                      # the listing's motor numbers
FORWARD, REVERSE = 0, 1                 # the listing's direction codes
COUNTS_PER_REV = 2000                   # HEDS-5600, 4x quadrature (robot.md section 5)
IN_PER_REV = 8.29576                    # the listing's wheel travel per revolution
IN_PER_COUNT = IN_PER_REV / COUNTS_PER_REV
TRACK_IN = 31.0 / math.pi               # Goto_Target's 31.0 in spin circumference -> 9.87 in
M_PER_IN = 0.0254
SAMPLE_S = 0.004096                     # HCTL-1100 sample period with R0FH = 0xFF
COUNTER_BITS = 24                       # actual position register R12H-R14H

BASE_VELOCITY = 8        # counts/sample: the listing's obstacle-avoidance base (`8 + left_o`)
MAX_VELOCITY = 16        # counts/sample, about 0.4 m/s, under the 0.5 m/s of App. 1
ACCELERATION = 15        # the listing's acceleration argument for its profile moves
STEER_TIME_S = 1.0
MAX_TURN = 3             # counts/sample of wheel-speed difference / 2: about 35 deg/s, 15 deg per
                         # sonar packet (0.43 s), so the readings keep up with the turn
KEEP_OFF_IN = 10.0       # a side or diagonal reading under this turns the robot away ...
KEEP_OFF_GAIN = 4.0      # ... by this many degrees per inch short: the board hears nothing
                         # nearer than 6 in (blanking), and a silent module stalls it
KEEP_OFF_SENSORS = {"Left_Forward": -1, "Left": -1, "Right_Forward": 1, "Right": 1}
SONAR_STALE_S = 1.5      # no packet for this long (3.5 packet periods): the readings are stale
CLA_HOLD = 0.1           # keep the previous direction's subset while >= this x the largest area
TARGET_RADIUS_M = 0.10
BODY_RADIUS_M = 0.15      # the round body: a reading is from its rim, so the obstacle lies this
                           # much farther from the centre than it reads
PATH_HALF_WIDTH_M = 0.15   # half the strip the body sweeps along its arc
                           # (params["path_half_width_m"])
BEAM_HALF_DEG = 15.0       # the echo may come from this far either side of the sensor's axis
# each fuzzy input's bearing (thesis convention, negative = left; robot.md section 6: the left
# diagonal sits at 300 deg clockwise = -60, the default of the sonar ring)
SENSOR_BEARING_DEG = {"Forward": 0.0, "Right_Forward": 45.0, "Right": 90.0, "Right_Rear": 135.0,
                      "Rear": 180.0, "Left_Rear": -135.0, "Left": -90.0, "Left_Forward": -60.0}
BEAM_SAMPLES = 7
CONTACT_IN = 8.0           # a reading this short may be an obstacle touching the rim: the board
                           # hears nothing inside its 6 in blanking and reports 6-8 in (the close
                           # multiples) with the box 1.5 cm off the rim
CONTACT_BEARING_DEG = 0.0   # ... placed at the rim only for the front pair, whose beam covers the
                            # path: a diagonal or side 6-8 in off is as read (the obstacles-tight
                            # room's gap leaves 2 cm beside the body, the bin 17 cm)
PATH_LOOK_M = 1.0          # how far along the arc to look (NEAR is 0 from 36 in = 0.91 m)
PATH_SWEEP_DEG = 90.0      # ... and through at most this much turn (the next decisions re-plan)
PATH_STEP_M = 0.02
STOP_M = 0.12              # the speed law: no forward part with this little free path ...
GO_M = 0.45                # ... full forward part from this much (ramp between)
DETOUR_POLICIES = ("side", "off")
DETOUR_LEVEL = 0.5         # the way to the target is shut: mu_Disallowed at it this high, ...
DETOUR_OPEN_M = GO_M       # ... or less free path than this along the arc towards it
DETOUR_SIDE_MARGIN_IN = 2.0  # a flank this much nearer than the other picks the detour's side
FINAL_APPROACH_M = 0.40  # this near the target, readings beyond it are dropped: obstacles-tight's
                         # target sits 0.4 m from two walls, NEAR everywhere at 10 in
FAR_IN = 255.0           # what a dropped reading becomes: the board's "nothing heard"
PLOT_EVERY = 40          # decisions between plots (2 s at PERIOD_MS)
MAX_PLOTS = 50
WIRE = "fuzzy"
DEFAULT_RULES = "as-printed"   # when params has no "fuzzy_rules"


def counts_delta(new, old, bits=COUNTER_BITS):
    """Signed difference of two readings of a wrapping two's-complement counter."""
    span = 1 << bits
    return ((new - old + span // 2) % span) - span // 2


class Odometry:
    """Dead reckoning in room coordinates (metres; heading degrees, 0 = +x, counter-clockwise)."""

    def __init__(self, x, y, heading_deg):
        self.x, self.y, self.heading = float(x), float(y), float(heading_deg)
        self.last = None                # (left, right) counts at the previous update
        self.travelled_m = 0.0

    def update(self, left_counts, right_counts):
        """Advance by the wheel travel since the previous reading; returns the pose."""
        if self.last is None:
            self.last = (left_counts, right_counts)
            return self.pose
        dl = counts_delta(left_counts, self.last[0]) * IN_PER_COUNT * M_PER_IN
        dr = counts_delta(right_counts, self.last[1]) * IN_PER_COUNT * M_PER_IN
        self.last = (left_counts, right_counts)
        ds = (dl + dr) / 2.0
        dtheta = (dr - dl) / (TRACK_IN * M_PER_IN)          # radians, counter-clockwise
        mid = math.radians(self.heading) + dtheta / 2.0
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.heading = (self.heading + math.degrees(dtheta)) % 360.0
        self.travelled_m += abs(ds)
        return self.pose

    @property
    def pose(self):
        return (self.x, self.y, self.heading)


def target_angle(pose, target):
    """Angle from the heading to the target in the thesis's convention (negative = left)."""
    x, y, heading = pose
    bearing = math.degrees(math.atan2(target[1] - y, target[0] - x))
    return float(fuzzy.wrap180(heading - bearing))


def wheel_velocities(steer_deg, speed=1.0, base=BASE_VELOCITY, steer_time_s=STEER_TIME_S,
                     max_velocity=MAX_VELOCITY, max_turn=MAX_TURN):
    """(left, right) signed counts per sample that steer towards steer_deg (positive = right),
    the forward part base * max(0, cos(steer)) times `speed` (0..1, see speed_factor)."""
    theta = math.radians(steer_deg)
    forward = base * max(0.0, math.cos(theta)) * speed
    wheel_in_s = (theta / steer_time_s) * TRACK_IN / 2.0     # right turn: left wheel faster
    turn = max(-max_turn, min(max_turn, wheel_in_s / IN_PER_COUNT * SAMPLE_S))
    clamp = lambda v: max(-max_velocity, min(max_velocity, v))
    left, right = round(clamp(forward + turn)), round(clamp(forward - turn))
    if left == right == 0 and abs(steer_deg) >= 1.0:       # held still: turn at the least speed
        left, right = (1, -1) if steer_deg > 0 else (-1, 1)
    return left, right


def motor_command(velocity):
    """Signed counts per sample -> (speed, direction) as Set_Integral_Velocity takes them."""
    return (abs(velocity), REVERSE if velocity < 0 else FORWARD)


def swept_arc(steer_deg, length_m=PATH_LOOK_M, sweep_deg=PATH_SWEEP_DEG, step_m=PATH_STEP_M):
    """Centre positions (N, 2; x ahead, y left, metres) along the arc the robot would follow at
    full forward speed towards steer_deg (the wheel velocities with speed 1); empty when that
    has no forward part (a turn on the spot sweeps nothing new for a round body)."""
    left, right = wheel_velocities(steer_deg)
    v = (left + right) / 2.0
    if v <= 0:
        return np.zeros((0, 2))
    kappa = (right - left) / (TRACK_IN * M_PER_IN) / v          # 1/m, positive = curving left
    s = np.arange(0.0, length_m + 1e-9, step_m)
    if abs(kappa) > 1e-9:
        s = s[s * abs(kappa) <= math.radians(sweep_deg)]
        phi = s * kappa
        return np.stack([np.sin(phi) / kappa, (1.0 - np.cos(phi)) / kappa], axis=1)
    return np.stack([s, np.zeros_like(s)], axis=1)


def obstacle_points(name, reading_in, beam=BEAM_HALF_DEG, body=BODY_RADIUS_M,
                    contact_in=CONTACT_IN):
    """Where the obstacle behind one reading may lie (x ahead, y left, metres from the centre):
    body + reading from the centre, anywhere across the beam; at the rim (body) when the reading
    is contact_in or less (the board reports 6-8 in for an obstacle touching the rim)."""
    bearing = SENSOR_BEARING_DEG[name]
    spread = np.radians(-(bearing + np.linspace(-beam, beam, BEAM_SAMPLES)))   # thesis: + = right
    touching = reading_in <= contact_in and abs(bearing) <= CONTACT_BEARING_DEG
    r = body if touching else reading_in * M_PER_IN + body
    return np.stack([r * np.cos(spread), r * np.sin(spread)], axis=1)


def free_length(readings, steer_deg, half_width=PATH_HALF_WIDTH_M, look_m=PATH_LOOK_M,
                beam=BEAM_HALF_DEG, body=BODY_RADIUS_M, contact_in=CONTACT_IN):
    """(free m, side): how far the centre may follow swept_arc(steer_deg) before the body's
    strip (half_width either side) meets an obstacle placed by any reading (obstacle_points),
    and the side of the arc that first obstacle lies on (+1 right, -1 left, 0 none). look_m
    when nothing is met; 0 when the arc is empty (no forward part)."""
    arc = swept_arc(steer_deg, look_m)
    if not len(arc):
        return 0.0, 0
    pts = [obstacle_points(k, r, beam, body, contact_in) for k, r in readings.items()
           if r * M_PER_IN + body <= look_m + half_width]
    if not pts:
        return look_m, 0
    pts = np.concatenate(pts)
    gap = np.linalg.norm(arc[:, None, :] - pts[None, :, :], axis=2)
    rows = np.flatnonzero((gap < half_width - 1e-9).any(axis=1))
    if not len(rows):
        return look_m, 0
    i = int(rows[0])
    j = min(i + 1, len(arc) - 1)
    ahead = arc[j] - arc[i] if j > i else arc[i] - arc[max(i - 1, 0)]
    if not ahead.any():
        ahead = np.array([1.0, 0.0])
    rel = pts[int(gap[i].argmin())] - arc[i]
    cross = ahead[0] * rel[1] - ahead[1] * rel[0]          # > 0: the blocker is left of the arc
    return float(i * PATH_STEP_M), (-1 if cross > 0 else 1)


def speed_factor(free_m, stop=STOP_M, go=GO_M):
    """The speed law: the fraction of the forward part kept with free_m of free path."""
    return min(1.0, max(0.0, (free_m - stop) / (go - stop)))


def half_set(mu, target_deg, side):
    """mu with the directions on the other side of target_deg (side -1 = left) set to 0."""
    off = fuzzy.wrap180(fuzzy.DIRECTIONS - target_deg)
    return np.where(off * side > 0, mu, 0.0)


def detour_steering(d, side, level=DETOUR_LEVEL):
    """A committed detour's steering angle: CLA of the fused set's half on `side` of the target
    angle, else (that half empty) the direction on that side nearest the target whose
    mu_Disallowed is under `level`; (angle or None, how) with how "cla" or "edge"."""
    angle = fuzzy.defuzz_cla(half_set(d.fused, d.target_angle, side))
    if angle is not None:
        return angle, "cla"
    off = fuzzy.wrap180(fuzzy.DIRECTIONS - d.target_angle)
    free = (off * side > 0) & (d.disallowed < level)
    if not free.any():
        return None, "edge"
    return float(fuzzy.DIRECTIONS[free][np.abs(off[free]).argmin()]), "edge"


def way_shut(d, readings, half_width=PATH_HALF_WIDTH_M, level=DETOUR_LEVEL, open_m=DETOUR_OPEN_M):
    """Whether the way to the target is shut: mu_Disallowed at the target angle `level` or
    more, or (target ahead of the axle) less than open_m of free path along the arc to it."""
    ta = d.target_angle
    if float(d.disallowed[np.abs(fuzzy.wrap180(fuzzy.DIRECTIONS - ta)).argmin()]) >= level:
        return True
    return abs(ta) < 90.0 and free_length(readings, ta, half_width)[0] < open_m


def detour_side(readings, off_deg, margin=DETOUR_SIDE_MARGIN_IN):
    """Which side of the target a detour commits to (-1 left, +1 right): away from the nearer
    flank (diagonal and side readings) when one is `margin` nearer than the other, else the side
    CLA's angle lies on (off_deg = steering - target angle), right when that is 0."""
    flank = {s: min(readings[k] for k, v in KEEP_OFF_SENSORS.items() if v == s) for s in (-1, 1)}
    if abs(flank[-1] - flank[1]) >= margin:
        return 1 if flank[-1] < flank[1] else -1
    return -1 if off_deg < 0 else 1


def keep_off(readings, limit=KEEP_OFF_IN, gain=KEEP_OFF_GAIN):
    """Steering bias (deg, positive = right) away from sides and diagonals nearer than limit."""
    bias = 0.0
    for name, side in KEEP_OFF_SENSORS.items():
        bias -= side * gain * max(0.0, limit - readings[name])
    return bias


def least_disallowed(decision):
    """Fallback direction: minimum of Disallowed, ties broken towards the target angle."""
    dis = decision.disallowed
    cand = fuzzy.DIRECTIONS[dis <= dis.min() + 1e-9]
    off = abs(fuzzy.wrap180(cand - decision.target_angle))
    return float(cand[int(off.argmin())])


class FuzzyNavigator:
    """The navigator's state and one decision step; `task` is the kernel task body."""

    def __init__(self, bb, params, hw, now_ns, delay=None):
        # hw: object with the controller.motion helpers; now_ns: callable -> virtual ns
        self.bb, self.hw, self.now_ns, self.delay = bb, hw, now_ns, delay
        self.target = _pair(params, "target", 2)
        start = _pair(params, "start", 3)
        self.method = str(params.get("defuzz") or "CLA").upper()
        if self.method not in fuzzy.METHODS:
            raise ValueError(f"defuzz={params.get('defuzz')!r}: not one of {fuzzy.METHODS}")
        self.rules = fuzzy.TARGET_RULE_SETS[params.get("fuzzy_rules") or DEFAULT_RULES]
        self.shapes = fuzzy.NEAR_SHAPE_SETS[params.get("near_shapes", "5.3.5")]
        self.front = params.get("front_sensor", "min")
        self.hold = float(params.get("cla_hold", CLA_HOLD))
        self.goal = None                # world direction (deg, ccw) of the last steering command
        self.holding = False
        self.radius = float(params.get("target_radius_m", TARGET_RADIUS_M))
        self.plot_every = int(params.get("plot_every", PLOT_EVERY))
        self.max_plots = int(params.get("max_plots", MAX_PLOTS))
        self.odo = Odometry(*start)
        self.out = os.path.join(params["out_dir"], "fuzzy") if params.get("out_dir") else None
        self.log = None
        self.decisions = 0
        self.plots = 0
        self.velocities = None          # last (left, right) sent
        self.waiting = False
        self.stale = False
        self.keeping_off = False
        self.keep_off = float(params.get("keep_off_in", KEEP_OFF_IN))
        self.last_packet_ns = None
        self.stale_ns = int(float(params.get("sonar_stale_s", SONAR_STALE_S)) * 1e9)
        self.blocked = False
        self.detour = str(params.get("detour") or "side")
        if self.detour not in DETOUR_POLICIES:
            raise ValueError(f"detour={self.detour!r}: not one of {DETOUR_POLICIES}")
        self.side = None                # committed detour side: -1 left, +1 right, None
        self.on_edge = False
        self.path_half_width = float(params.get("path_half_width_m", PATH_HALF_WIDTH_M))
        self.final_approach = float(params.get("final_approach_m", FINAL_APPROACH_M))
        self.approaching = False
        self.done = False
        self.last_decision = None
        self.last_steer = None          # the steering sent with last_decision (its plot marks it)

    # ---- hardware ----
    def begin(self):
        """The listing's motor start-up, then the first odometry reading."""
        self.hw.Clear_Motor_Flag_Registers()
        self.hw.Reset_Motor_Counters()
        self.bb.active_behaviour = "fuzzy"
        self.read_odometry()
        if self.out:
            os.makedirs(self.out, exist_ok=True)
            self.log = open(os.path.join(self.out, "decisions.jsonl"), "w")

    def read_odometry(self):
        return self.odo.update(self.hw.Read_Actual_Counts(LEFT), self.hw.Read_Actual_Counts(RIGHT))

    def drive(self, left, right):
        """Send integral-velocity commands, only when they change (saves bus cycles)."""
        if self.velocities == (left, right):
            return
        for motor, v in ((LEFT, left), (RIGHT, right)):
            speed, direction = motor_command(v)
            self.hw.Set_Integral_Velocity(motor, speed, ACCELERATION, direction)
        self.velocities = (left, right)

    # ---- one pass ----
    def step(self):
        """Odometry, arrival check, one fuzzy decision and its motor commands."""
        pose = self.read_odometry()
        if self.done:
            return
        dist = math.hypot(self.target[0] - pose[0], self.target[1] - pose[1])
        if dist <= self.radius:
            self.arrive(pose, dist)
            return
        distance = list(self.bb.distance[:9])
        if not any(distance):
            self.drive(0, 0)
            if not self.waiting:
                self.protocol("waiting-for-sonar", detail="distance[0..8] all 0: standing still")
            self.waiting = True
            return
        self.waiting = False
        if self.sonar_stale():
            return
        readings = self.beyond_target(fuzzy.sensor_inputs(distance, self.front), dist)
        prefer = None if self.goal is None else float(fuzzy.wrap180(pose[2] - self.goal))
        d = fuzzy.decide(target_angle(pose, self.target), readings, self.method, self.rules,
                         self.shapes, prefer, self.hold)
        steer = self.detour_steer(d, readings, d.steering)
        holding = "cla-hold" in d.flags and self.side is None
        if holding and not self.holding:
            self.protocol("cla-hold", kept=round(steer, 3),
                          largest=round(fuzzy.defuzz_cla(d.fused), 3))
        self.holding = holding
        if steer is None:
            steer = least_disallowed(d)
            left, right = wheel_velocities(90.0 if steer >= 0 else -90.0)   # spin in place
            self.protocol("no-allowed-direction", turn_towards=steer)
        else:
            bias = keep_off(readings, self.keep_off)
            if bias and not self.keeping_off:
                self.protocol("keep-off", bias=round(bias, 3))
            self.keeping_off = bool(bias)
            steer = float(fuzzy.wrap180(steer + bias))
            left, right = self.forward_speed(readings, steer)
        if "cla-tie" in d.flags and self.side is None:
            self.protocol("cla-tie", chosen=steer)
        self.goal = (pose[2] - steer) % 360.0       # steering is clockwise, room angles are not
        self.drive(left, right)
        self.record(d, pose, steer, (left, right))

    def forward_speed(self, readings, steer):
        """The wheel velocities towards steer, the forward part by the free path along its arc."""
        free, side = free_length(readings, steer, self.path_half_width)
        left, right = wheel_velocities(steer, speed_factor(free))
        blocked = left == right == 0
        if blocked:                     # straight at a blocker: turn away from it on the spot
            left, right = (-1, 1) if side > 0 else (1, -1)
            if not self.blocked:
                self.protocol("path-blocked", steer=round(steer, 3), free_m=round(free, 3))
        self.blocked = blocked
        return left, right

    def detour_steer(self, d, readings, steer):
        """params["detour"] = "side": keep to one side of the target while the way to it is shut."""
        if self.detour == "off" or self.method != "CLA" or steer is None and self.side is None:
            return steer
        if not way_shut(d, readings, self.path_half_width):
            self.side, self.on_edge = None, False
            return steer
        if self.side is None:
            self.side = detour_side(readings, fuzzy.wrap180(steer - d.target_angle))
            self.protocol("detour", side="right" if self.side > 0 else "left",
                          target_angle=round(d.target_angle, 3), steer=round(steer, 3))
        angle, how = detour_steering(d, self.side)
        edge = how == "edge"
        if edge and not self.on_edge:
            self.protocol("detour-edge", side="right" if self.side > 0 else "left",
                          steer=None if angle is None else round(angle, 3))
        self.on_edge = edge
        return angle

    def beyond_target(self, readings, dist_m):
        """Within final_approach_m, drop readings farther than the target: they cannot block it."""
        near = dist_m <= self.final_approach
        if near and not self.approaching:
            self.protocol("final-approach", distance_m=round(dist_m, 4))
        self.approaching = near
        if not near:
            return readings
        return {k: (FAR_IN if v * M_PER_IN > dist_m else v) for k, v in readings.items()}

    def sonar_stale(self):
        """Stand still while no packet has come for SONAR_STALE_S (e.g. the board has stalled)."""
        if self.last_packet_ns is None:          # no packet hook (bench use): cannot tell
            return False
        stale = self.now_ns() - self.last_packet_ns > self.stale_ns
        if stale:
            self.drive(0, 0)
            if not self.stale:
                self.protocol("sonar-stale", last_packet_s=round(self.last_packet_ns / 1e9, 6),
                              detail="no sonar packet: standing still")
        self.stale = stale
        return stale

    def packet(self, t_s=None, distances=None):
        """Host hook chained behind bb.on_packet: note when the readings were renewed."""
        self.last_packet_ns = self.now_ns()

    def arrive(self, pose, dist):
        self.drive(0, 0)
        self.done = True
        reason = (f"reached target ({self.target[0]:.3f}, {self.target[1]:.3f}) m: "
                  f"{dist:.3f} m by odometry (radius {self.radius:.2f} m)")
        self.bb.mission_result = ("success", reason)
        self.bb.report({"kind": "target", "what": "reached", "x": round(pose[0], 4),
                        "y": round(pose[1], 4), "distance_m": round(dist, 4)})
        if self.last_decision is not None:
            self.plot(self.last_decision, "final", self.last_steer)
        if self.log:
            self.log.close()
            self.log = None

    def task(self, data=None):
        """Kernel task body: start-up, then an endless loop of step + OSTimeDlyHMSM."""
        self.begin()
        while True:
            self.step()
            self.delay(0, 0, 0, PERIOD_MS)

    # ---- reporting ----
    def protocol(self, what, **detail):
        self.bb.report({"kind": "protocol", "wire": WIRE, "what": what, **detail})

    def record(self, d, pose, steer, velocities):
        self.last_decision, self.last_steer = d, steer
        n = self.decisions
        self.decisions += 1
        if self.log:
            line = {"t": round(self.now_ns() / 1e9, 6), "n": n,
                    "pose": [round(v, 4) for v in pose], "steer": round(steer, 3),
                    "velocities": list(velocities), "readings": d.readings, "side": self.side,
                    **d.summary()}
            self.log.write(json.dumps(line, sort_keys=True, separators=(",", ":")) + "\n")
            self.log.flush()
        if n % self.plot_every == 0:
            self.plot(d, f"{n:05d}", steer)

    def plot(self, d, label, steer=None):
        """A decision's plot, drawn when the run ends (`bb.at_end`): matplotlib inside the task
        would cost the run ~150 ms of CPU per virtual second. Each Decision is a new object."""
        if not self.out or self.plots >= self.max_plots:
            return
        t = self.now_ns() / 1e9
        path, title = os.path.join(self.out, f"decision_{label}.png"), f"t = {t:.2f} s, decision {label}"

        def draw():
            from controller import fuzzy_plot    # matplotlib only when plots are wanted
            fuzzy_plot.plot_decision(d, path, title=title, applied=steer)
        self.bb.at_end.append(draw)
        self.plots += 1


def _pair(params, key, n):
    value = params.get(key)
    if value is None or len(value) != n:
        raise ValueError(f"fuzzy navigator: params[{key!r}] must be {n} numbers, got {value!r}")
    return tuple(float(v) for v in value)


def create_tasks(k, bb, params):
    """Create Acquire_Sonar_Data (11) and the fuzzy navigator (16) on kernel k; returns it."""
    from controller import motion
    from controller.sonar import Acquire_Sonar_Data
    nav = FuzzyNavigator(bb, params, motion, lambda: k.now_ns, k.OSTimeDlyHMSM)
    bb.fuzzy_navigator = nav             # host hook: the live view shows its last decision
    host_hook = getattr(bb, "on_packet", None)

    def on_packet(t_s, distances):
        nav.packet(t_s, distances)
        if host_hook is not None:
            host_hook(t_s, distances)
    bb.on_packet = on_packet
    k.OSTaskCreateExt(Acquire_Sonar_Data, TASK_SONAR_PRIO, "Acquire_Sonar_Data", data=bb)
    k.OSTaskCreateExt(nav.task, TASK_TARGET_PRIO, "Fuzzy_Navigator", data=bb)
    return nav
