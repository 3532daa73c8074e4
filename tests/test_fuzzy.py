"""Fuzzy navigator of thesis chapter 5: memberships, rules, fusion, defuzzifiers, task maths."""
import math
import sys
import types

import numpy as np
import pytest

import controller
from controller import fuzzy
from controller import fuzzy_plot
from controller.behaviours import fuzzy_navigator as nav

X = fuzzy.DIRECTIONS


def at(mu, angle):
    """Membership of the grid point at an integer angle."""
    return float(mu[int(np.flatnonzero(X == angle)[0])])


def example():
    """The worked example of 5.3.1-5.3.4 (Fig. 59): target -36 deg, Fig. 63's sonar readings."""
    return fuzzy.decide(-36.0, fuzzy.example_readings(), "CLA", fuzzy.TARGET_RULES_EXAMPLE)


# ---- fuzzification --------------------------------------------------------------------------

def test_grid_is_360_directions_one_degree_apart():
    assert len(X) == 360 and X[0] == -179 and X[-1] == 180
    assert np.all(np.diff(X) == 1)


def test_target_minus_36_is_0_8_around_minus_45_and_0_2_around_0():
    mu = fuzzy.target_memberships(-36.0)
    assert mu[-45.0] == 0.8 and mu[0.0] == 0.2                 # 5.3.1, exactly
    assert all(v == 0.0 for c, v in mu.items() if c not in (-45.0, 0.0))


def test_target_plus_36_mirrors_it():
    mu = fuzzy.target_memberships(36.0)                         # 5.3.5's own example
    assert mu[45.0] == 0.8 and mu[0.0] == 0.2


@pytest.mark.parametrize("angle", [-180.0, -179.5, -136.0, -90.0, -12.3, 0.0, 44.9, 135.0, 179.0, 180.0])
def test_target_memberships_sum_to_one_with_at_most_two_terms(angle):
    mu = fuzzy.target_memberships(angle)
    assert sum(mu.values()) == pytest.approx(1.0, abs=1e-12)
    assert sum(1 for v in mu.values() if v > 0) <= 2


def test_target_terms_wrap_through_180():
    mu = fuzzy.target_memberships(-170.0)
    assert mu[180.0] == pytest.approx(35 / 45) and mu[-135.0] == pytest.approx(10 / 45)


def test_forward_output_set_is_flat_to_22_5_and_zero_at_45():
    f = lambda a: fuzzy.trapezoid(a, 0.0)
    assert f(0) == 1.0 and f(22.5) == 1.0 and f(-22.5) == 1.0
    assert f(33.75) == 0.5 and f(-33.75) == 0.5
    assert f(45) == 0.0 and f(-45) == 0.0 and f(90) == 0.0


def test_rear_output_set_wraps_round_180():
    rear = fuzzy.direction_set("Rear")
    assert at(rear, 180) == 1.0 and at(rear, -170) == 1.0 and at(rear, 160) == 1.0
    assert at(rear, -135) == 0.0 and at(rear, 135) == 0.0


def test_forward_near_is_1_below_18_and_0_from_36_with_27_giving_0_5():
    full, zero = fuzzy.NEAR_SHAPES["Forward"]
    assert (full, zero) == (18.0, 36.0)
    assert fuzzy.near(17, full, zero) == 1.0 and fuzzy.near(18, full, zero) == 1.0
    assert fuzzy.near(27, full, zero) == 0.5                    # 5.3.5's example
    assert fuzzy.near(36, full, zero) == 0.0 and fuzzy.near(80, full, zero) == 0.0


def test_fig63_firing_strengths_are_0_1_and_0_8():
    s = fuzzy.near_strengths(fuzzy.example_readings())
    assert s["Forward"] == 0.0                                   # 0 deg sensor, 80 in
    assert s["Left_Forward"] == 1.0                              # -45 deg sensor, 13 in
    assert s["Right_Forward"] == 0.8                             # 45 deg sensor, 20 in
    assert all(s[k] == 0.0 for k in ("Left", "Right", "Left_Rear", "Right_Rear", "Rear"))


def test_front_obstacle_counts_nearer_than_a_diagonal_one_at_20_in():
    assert fuzzy.near(20, *fuzzy.NEAR_SHAPES["Forward"]) > fuzzy.near(20, *fuzzy.NEAR_SHAPES["Right_Forward"])
    assert fuzzy.near(20, *fuzzy.NEAR_SHAPES_5_3_2["Forward"]) == 1.0     # 5.3.2: 1 below 20 in


def test_sensor_inputs_map_the_robots_nine_sonars():
    distance = [30, 41, 42, 43, 44, 45, 46, 47, 25]
    r = fuzzy.sensor_inputs(distance)
    assert r["Forward"] == 25                                    # nearer of distance[0] and [8]
    assert (r["Right_Forward"], r["Right"], r["Right_Rear"], r["Rear"]) == (41, 42, 43, 44)
    assert (r["Left_Rear"], r["Left"], r["Left_Forward"]) == (45, 46, 47)
    assert fuzzy.sensor_inputs(distance, "right")["Forward"] == 30
    with pytest.raises(ValueError):
        fuzzy.sensor_inputs(distance, "mean")


# ---- rules and inference --------------------------------------------------------------------

def test_target_rule_table_is_kept_exactly_as_printed():
    assert fuzzy.TARGET_RULES_AS_PRINTED == (
        (0.0, "Forward"), (-45.0, "Left"), (45.0, "Right"), (-90.0, "Left_Forward"),
        (90.0, "Right_Forward"), (-135.0, "Left_Rear"), (135.0, "Right_Rear"), (180.0, "Rear"))
    assert fuzzy.TARGET_RULES_EXAMPLE == ((0.0, "Forward"), (-45.0, "Left_Forward"))


def test_printed_table_sends_a_minus_45_target_to_the_left_set():
    printed, _ = fuzzy.desired_direction(-45.0, fuzzy.TARGET_RULES_AS_PRINTED)
    consistent, _ = fuzzy.desired_direction(-45.0, fuzzy.TARGET_RULES_CONSISTENT)
    assert at(printed, -90) == 1.0 and at(printed, -45) == 0.0
    assert at(consistent, -45) == 1.0 and at(consistent, -90) == 0.0


def test_obstacle_rules_are_the_eight_of_5_3_5():
    assert dict(fuzzy.OBSTACLE_RULES) == {n: n for n in fuzzy.DIRECTION_CENTRES}


def test_desired_direction_is_the_weighted_sum_of_fig61():
    d = example()
    assert at(d.desired, -45) == pytest.approx(0.8)              # Left-Forward at 0.8 alone
    assert at(d.desired, -23) == pytest.approx(0.8 + 0.2 * (22 / 22.5))   # both rules add
    assert at(d.desired, 0) == pytest.approx(0.2) and at(d.desired, 22) == pytest.approx(0.2)
    assert at(d.desired, -90) == 0.0 and at(d.desired, 45) == 0.0
    assert d.target_strengths[-45.0] == 0.8 and d.target_strengths[0.0] == 0.2


def test_disallowed_direction_is_the_max_of_clipped_rule_outputs():
    d = example()
    assert at(d.disallowed, -45) == 1.0 and at(d.disallowed, -30) == 1.0
    assert at(d.disallowed, 45) == 0.8 and at(d.disallowed, 30) == 0.8   # clipped at 0.8
    assert at(d.disallowed, 0) == 0.0 and at(d.disallowed, 90) == 0.0
    assert at(d.disallowed, -11) == pytest.approx(11 / 22.5)


def test_fusion_is_min_of_desired_and_not_disallowed():
    rng = np.random.default_rng(7)
    a, b = rng.random(360), rng.random(360)
    assert np.array_equal(fuzzy.fuse(a, b), np.minimum(a, 1.0 - b))
    d = example()
    assert np.array_equal(d.fused, np.minimum(d.desired, 1.0 - d.disallowed))
    assert at(d.fused, -45) == 0.0                               # the obstacle's direction


# ---- defuzzification: the worked example (Figs 64-67) ---------------------------------------

def test_worked_example_mom_coa_cla_and_why_cla_is_used():
    """Thesis (drawn figures): MOM 0, COA -37, CLA 5. From the text's shapes: MOM -10, COA
    -18.1, CLA +3.4. The property of 5.3.4 holds: COA falls between the two peaks in a strongly
    disallowed direction; CLA picks the larger right-hand subset and steers clear."""
    d = example()
    assert d.angles["MOM"] == -10.0
    assert d.angles["COA"] == pytest.approx(-18.1228, abs=1e-3)
    assert d.angles["CLA"] == pytest.approx(3.3513, abs=1e-3)
    runs = fuzzy.subsets(d.fused)
    assert len(runs) == 2
    peaks = sorted(float(X[r][np.argmax(d.fused[r])]) for r in runs)
    assert peaks == [-77.0, -10.0] or peaks == [-78.0, -10.0]
    coa, cla = d.angles["COA"], d.angles["CLA"]
    dis = lambda a: float(np.interp(a, X, d.disallowed))
    fus = lambda a: float(np.interp(a, X, d.fused))
    assert peaks[0] < coa < peaks[1]
    assert dis(coa) >= 0.75 and fus(coa) < 0.25                 # COA: mostly disallowed
    assert dis(cla) < 0.2 and fus(cla) > 0.0                     # CLA: allowed, to the right
    right = max(runs, key=lambda r: d.fused[r].sum())
    assert X[right[0]] <= cla <= X[right[-1]] and int(X[right[0]]) == -22
    assert np.array_equal(d.cla_subset, right)
    assert d.steering == cla and d.flags == []


def test_printed_rule_table_turns_the_example_round_the_left():
    d = fuzzy.decide(-36.0, fuzzy.example_readings(), "CLA", fuzzy.TARGET_RULES_AS_PRINTED)
    assert d.angles["CLA"] < -90 and d.angles["MOM"] == -99.0


def test_defuzzify_selects_by_name_and_rejects_unknown():
    d = example()
    for m in fuzzy.METHODS:
        assert fuzzy.defuzzify(d.fused, m) == d.angles[m]
    with pytest.raises(ValueError):
        fuzzy.defuzzify(d.fused, "BOA")
    with pytest.raises(ValueError):
        fuzzy.decide(0.0, fuzzy.example_readings(), "centroid")


def test_empty_set_has_no_crisp_value_and_is_flagged():
    zero = np.zeros(360)
    assert fuzzy.defuzz_mom(zero) is None and fuzzy.defuzz_coa(zero) is None
    assert fuzzy.defuzz_cla(zero) is None and fuzzy.subsets(zero) == []
    boxed = {n: 5.0 for n in fuzzy.DIRECTION_CENTRES}
    d = fuzzy.decide(0.0, boxed, "COA")
    assert d.steering is None and d.flags == ["no-allowed-direction"]


def test_cla_subset_through_the_rear_is_one_run_and_centred_on_180():
    mu = fuzzy.direction_set("Rear")
    runs = fuzzy.subsets(mu)
    assert len(runs) == 1 and len(runs[0]) == 89
    assert abs(fuzzy.defuzz_cla(mu)) == pytest.approx(180.0)
    assert fuzzy.defuzz_coa(mu) == pytest.approx(90 / 89 * 180 / 45, abs=3)   # linear COA: near 0


def test_cla_tie_goes_to_the_subset_nearer_ahead_and_is_flagged():
    mu = np.minimum(fuzzy.direction_set("Forward"), 1 - fuzzy.direction_set("Forward"))
    d = fuzzy.decide(0.0, {**{n: 255.0 for n in fuzzy.DIRECTION_CENTRES}, "Forward": 10.0})
    assert np.allclose(d.fused, mu)
    assert "cla-tie" in d.flags
    assert -37 < d.angles["CLA"] < -30                           # equally near ahead: the left one


# ---- plots ----------------------------------------------------------------------------------

def test_example_plots_render_to_png(tmp_path):
    d = example()
    one = fuzzy_plot.plot_decision(d, str(tmp_path / "example.png"), title="Fig. 59")
    four = fuzzy_plot.plot_figures(d, str(tmp_path / "figs"))
    assert [p.rsplit("/", 1)[1] for p in four] == [
        "fig64_fusion.png", "fig65_mom.png", "fig66_coa.png", "fig67_cla.png"]
    for p in [one, *four]:
        with open(p, "rb") as fh:
            head = fh.read(8)
        assert head == b"\x89PNG\r\n\x1a\n"


# ---- task maths without the kernel ----------------------------------------------------------

def test_odometry_straight_run_one_wheel_revolution():
    odo = nav.Odometry(1.0, 2.0, 90.0)
    odo.update(0, 0)
    x, y, h = odo.update(2000, 2000)
    assert x == pytest.approx(1.0, abs=1e-12) and y == pytest.approx(2.0 + 8.29576 * 0.0254)
    assert h == pytest.approx(90.0)


def test_odometry_spin_in_place_quarter_turn_left():
    quarter = 31.0 / 4 / nav.IN_PER_COUNT                        # Goto_Target's 31.0 in circle
    odo = nav.Odometry(0.0, 0.0, 0.0)
    odo.update(0, 0)
    x, y, h = odo.update(-quarter, quarter)
    assert h == pytest.approx(90.0) and math.hypot(x, y) < 1e-12


def test_odometry_arc_in_small_steps_lands_on_the_circle():
    odo = nav.Odometry(0.0, 0.0, 0.0)
    odo.update(0, 0)
    l = r = 0
    for _ in range(400):                                          # left 6, right 10 counts/step
        l, r = l + 6, r + 10
        odo.update(l, r)
    dl, dr = l * nav.IN_PER_COUNT * 0.0254, r * nav.IN_PER_COUNT * 0.0254
    track = nav.TRACK_IN * 0.0254
    theta = (dr - dl) / track
    radius = (dl + dr) / 2 / theta
    assert odo.heading == pytest.approx(math.degrees(theta) % 360)
    assert odo.x == pytest.approx(radius * math.sin(theta), abs=1e-6)
    assert odo.y == pytest.approx(radius * (1 - math.cos(theta)), abs=1e-6)


def test_counter_wrap_is_a_small_step():
    top = (1 << 23) - 10
    assert nav.counts_delta(-(1 << 23) + 10, top) == 20
    assert nav.counts_delta(top, -(1 << 23) + 10) == -20


@pytest.mark.parametrize("target,expected", [((1, 0), 90.0), ((0, 1), 0.0), ((-1, 0), -90.0),
                                             ((0, -1), 180.0), ((1, 1), 45.0)])
def test_target_angle_is_negative_to_the_left(target, expected):
    assert nav.target_angle((0.0, 0.0, 90.0), target) == pytest.approx(expected)


def test_steering_to_wheel_velocities():
    assert nav.wheel_velocities(0.0) == (8, 8)
    assert nav.wheel_velocities(3.0) == (8, 8)                   # under one count of difference
    l, r = nav.wheel_velocities(30.0)
    assert l > r > 0
    assert nav.wheel_velocities(-30.0) == (r, l)
    l90, r90 = nav.wheel_velocities(90.0)
    assert l90 == -r90 and l90 > 0                               # spin right in place
    l180, r180 = nav.wheel_velocities(-180.0)
    assert l180 == -r180 and l180 < 0                            # target behind: spin left
    assert nav.motor_command(-7) == (7, nav.REVERSE) and nav.motor_command(5) == (5, nav.FORWARD)


# ---- the navigator against a kinematic fake robot -------------------------------------------

BEARINGS = (0, 45, 90, 135, 180, 225, 270, 300, 0)               # robot.md section 6, clockwise
ROBOT_RADIUS_M = 0.15
FAR = {name: 255.0 for name in fuzzy.DIRECTION_CENTRES}   # nothing heard anywhere


class FakeRobot:
    """Fake motion helpers + blackboard: wheels follow the commands exactly, sonar by rays."""

    def __init__(self, pose, obstacles=()):
        self.x, self.y, self.h = pose
        self.counts = [0.0, 0.0]                                  # indexed by motor number
        self.vel = [0, 0]
        self.obstacles = obstacles
        self.distance = [0] * 20
        self.events, self.mission_result, self.active_behaviour = [], None, None
        self.calls = []
        self.t_ns = 0
        self.at_end = []                                          # the blackboard's deferred plots

    def end_of_run(self):
        for draw in self.at_end:
            draw()

    # controller.motion's contract
    def Clear_Motor_Flag_Registers(self):
        self.calls.append("clear")

    def Reset_Motor_Counters(self):
        self.calls.append("reset")
        self.counts = [0.0, 0.0]

    def Read_Actual_Counts(self, motor):
        return int(self.counts[motor])

    def Set_Integral_Velocity(self, motor, velocity, acceleration, direction):
        self.vel[motor] = -velocity if direction == nav.REVERSE else velocity

    # blackboard
    def report(self, event):
        self.events.append(event)

    def advance(self, dt_s):
        samples = dt_s / nav.SAMPLE_S
        per = nav.IN_PER_COUNT * 0.0254
        dl, dr = self.vel[nav.LEFT] * samples * per, self.vel[nav.RIGHT] * samples * per
        self.counts[nav.LEFT] += self.vel[nav.LEFT] * samples
        self.counts[nav.RIGHT] += self.vel[nav.RIGHT] * samples
        dth = (dr - dl) / (nav.TRACK_IN * 0.0254)
        mid = math.radians(self.h) + dth / 2
        self.x += (dl + dr) / 2 * math.cos(mid)
        self.y += (dl + dr) / 2 * math.sin(mid)
        self.h = (self.h + math.degrees(dth)) % 360
        self.t_ns += int(dt_s * 1e9)

    def sonar(self):
        self.distance[:9] = [self.ray(b) for b in BEARINGS]

    def ray(self, bearing_cw):
        best = 255.0
        for spread in (-15, -7.5, 0, 7.5, 15):                    # a 30 deg beam, coarsely
            a = math.radians(self.h - bearing_cw - spread)
            ux, uy = math.cos(a), math.sin(a)
            for (cx, cy, rad) in self.obstacles:
                fx, fy = cx - self.x, cy - self.y
                along = fx * ux + fy * uy
                perp2 = fx * fx + fy * fy - along * along
                if along > 0 and perp2 < rad * rad:
                    hit = along - math.sqrt(rad * rad - perp2) - ROBOT_RADIUS_M
                    best = min(best, max(0.0, hit) / 0.0254)
        return float(int(best))


def make_nav(robot, target, tmp_path=None, **extra):
    params = {"target": target, "start": (robot.x, robot.y, robot.h), "defuzz": "CLA",
              "out_dir": str(tmp_path) if tmp_path else None, **extra}
    return nav.FuzzyNavigator(robot, params, robot, lambda: robot.t_ns)


def run(robot, navigator, steps, sonar=True):
    navigator.begin()
    clearance = math.inf
    for _ in range(steps):
        if sonar:
            robot.sonar()
        navigator.step()
        robot.advance(nav.PERIOD_MS / 1000)
        for cx, cy, rad in robot.obstacles:
            clearance = min(clearance, math.hypot(robot.x - cx, robot.y - cy) - rad - ROBOT_RADIUS_M)
        if navigator.done:
            break
    return clearance


def test_navigator_waits_for_sonar_then_drives_and_logs(tmp_path):
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (1.0, 0.0), tmp_path)
    n.begin()
    assert robot.calls == ["clear", "reset"] and robot.active_behaviour == "fuzzy"
    n.step()
    n.step()
    waits = [e for e in robot.events if e.get("what") == "waiting-for-sonar"]
    assert len(waits) == 1 and waits[0]["kind"] == "protocol" and waits[0]["wire"] == "fuzzy"
    assert robot.vel == [0, 0]
    robot.sonar()
    n.step()
    assert robot.vel == [8, 8]                                    # target dead ahead, clear room
    log = (tmp_path / "fuzzy" / "decisions.jsonl").read_text().splitlines()
    assert len(log) == 1 and '"method":"CLA"' in log[0]
    assert not (tmp_path / "fuzzy" / "decision_00000.png").exists()   # drawn when the run ends
    robot.end_of_run()
    assert (tmp_path / "fuzzy" / "decision_00000.png").exists()


def test_navigator_reaches_an_open_target_and_stops(tmp_path):
    robot = FakeRobot((0.5, 0.5, 90.0))
    n = make_nav(robot, (1.5, 1.0), tmp_path)
    run(robot, n, 600)
    assert n.done and robot.mission_result[0] == "success"
    assert math.hypot(robot.x - 1.5, robot.y - 1.0) <= nav.TARGET_RADIUS_M + 0.01
    assert robot.vel == [0, 0]
    assert any(e.get("kind") == "target" for e in robot.events)
    robot.end_of_run()
    assert (tmp_path / "fuzzy" / "decision_final.png").exists()


@pytest.mark.parametrize("obstacle_y", [0.05, -0.1, 0.2])
def test_cla_with_consistent_rules_goes_round_an_obstacle_to_the_target(obstacle_y):
    robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, obstacle_y, 0.2)])
    n = make_nav(robot, (3.0, 0.0), fuzzy_rules="consistent")
    clearance = run(robot, n, 1500)
    assert n.done and robot.mission_result[0] == "success"
    assert clearance > 0.0                                        # never touched the obstacle
    assert any(e.get("what") == "detour" for e in robot.events)    # committed to one side


def test_printed_rule_table_gets_round_an_obstacle_on_the_line_only_with_the_detour():
    robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, 0.05, 0.2)])
    n = make_nav(robot, (3.0, 0.0))
    assert n.rules is fuzzy.TARGET_RULES_AS_PRINTED               # the default
    assert run(robot, n, 1500) > 0.0 and n.done                   # round it, never touching it
    detours = [e for e in robot.events if e.get("what") == "detour"]
    assert detours and {e["wire"] for e in detours} == {"fuzzy"}
    assert len({e["side"] for e in detours}) == 1                 # always round the same side
    robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, 0.05, 0.2)])
    n = make_nav(robot, (3.0, 0.0), detour="off")
    assert run(robot, n, 1500) > 0.0 and not n.done               # plain CLA: off it, never past


def test_final_approach_drops_readings_beyond_the_target_and_reports_once():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (1.0, 0.0))
    readings = {"Forward": 10.0, "Left": 4.0, "Right": 255.0}
    assert n.beyond_target(readings, 1.0) == readings             # farther than 0.4 m: as read
    assert not [e for e in robot.events if e.get("what") == "final-approach"]
    near = n.beyond_target(readings, 0.2)                          # 0.2 m = 7.9 in
    assert near == {"Forward": nav.FAR_IN, "Left": 4.0, "Right": 255.0}
    n.beyond_target(readings, 0.15)
    assert len([e for e in robot.events if e.get("what") == "final-approach"]) == 1


def test_keep_off_turns_away_from_a_near_side():
    far = {name: 255.0 for name in fuzzy.DIRECTION_CENTRES}
    assert nav.keep_off(far) == 0.0
    assert nav.keep_off({**far, "Right": 5.0}) == -20.0           # 5 in short x 4 deg: left
    assert nav.keep_off({**far, "Left_Forward": 8.0}) == 8.0


def test_navigator_steers_off_a_near_side_and_reports_it_once():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (3.0, 0.0))
    n.begin()
    robot.distance[:9] = [255, 255, 5, 255, 255, 255, 255, 255, 255]   # Right 5 in: -20 deg
    n.step()
    n.step()
    keep = [e for e in robot.events if e.get("what") == "keep-off"]
    assert len(keep) == 1 and keep[0]["bias"] == -20.0
    assert robot.vel[nav.LEFT] < robot.vel[nav.RIGHT]                   # turning left, away
    robot.distance[:9] = [255] * 9
    n.step()
    assert robot.vel == [8, 8] and not n.keeping_off


def test_wheel_velocities_turn_at_most_max_turn_and_never_stall():
    left, right = nav.wheel_velocities(90.0)
    assert (left, right) == (nav.MAX_TURN, -nav.MAX_TURN)
    assert nav.wheel_velocities(-3.0, speed=0.0) == (-1, 1)        # forward 0, turn rounds to 0


def test_navigator_stands_still_while_sonar_packets_stop():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (1.0, 0.0))
    n.begin()
    robot.sonar()
    n.packet()
    n.step()
    assert robot.vel == [8, 8]
    robot.t_ns += int(nav.SONAR_STALE_S * 1e9) + 1
    n.step()
    n.step()
    stale = [e for e in robot.events if e.get("what") == "sonar-stale"]
    assert len(stale) == 1 and robot.vel == [0, 0]
    n.packet()
    n.step()
    assert robot.vel == [8, 8]


def test_cla_hold_gets_round_an_obstacle_that_plain_cla_stalls_in_front_of():
    clear, done, holds = {}, {}, {}
    for hold in (0.0, nav.CLA_HOLD):
        robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, 0.05, 0.2)])
        n = make_nav(robot, (3.0, 0.0), fuzzy_rules="consistent", cla_hold=hold, detour="off")
        clear[hold], done[hold] = run(robot, n, 1500), n.done
        holds[hold] = [e for e in robot.events if e.get("what") == "cla-hold"]
    assert not done[0.0] and clear[0.0] > 0.0 and not holds[0.0]   # plain CLA: off it, never past
    assert done[nav.CLA_HOLD] and clear[nav.CLA_HOLD] > 0.0 and holds[nav.CLA_HOLD]


def test_front_reading_off_the_path_does_not_hold_the_robot_in_the_box_trap():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (1.0, 0.0), detour="off")
    n.begin()
    robot.distance[:9] = [18, 255, 255, 255, 255, 255, 255, 255, 18]   # 18 in: full NEAR
    n.step()
    n.step()
    steer = n.last_decision.steering
    assert steer == pytest.approx(-33.7, abs=0.1)                        # CLA: left of it
    assert (robot.vel[nav.LEFT], robot.vel[nav.RIGHT]) == (4, 10)        # drives off to the left
    ahead = {**FAR, "Forward": 18.0}
    assert nav.free_length(ahead, steer) == (nav.PATH_LOOK_M, 0)         # the box is off its arc
    assert nav.free_length(ahead, 0.0)[0] < 0.5                          # but on the straight one


@pytest.mark.parametrize("method", ["MOM", "COA"])
def test_mom_and_coa_stall_in_front_of_the_obstacle(method):
    robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, 0.05, 0.2)])
    n = make_nav(robot, (3.0, 0.0), defuzz=method, fuzzy_rules="consistent")
    clearance = run(robot, n, 400)          # its path blocked at STOP_M: no contact
    assert not n.done and nav.STOP_M < clearance < 0.3 and robot.vel[0] == -robot.vel[1]
    assert not any(e.get("what") == "detour" for e in robot.events)   # the detour is CLA's only


def test_navigator_boxed_in_spins_and_reports():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (1.0, 0.0))
    n.begin()
    robot.distance[:9] = [4] * 9
    n.step()
    ev = [e for e in robot.events if e.get("what") == "no-allowed-direction"]
    assert len(ev) == 1
    assert robot.vel[nav.LEFT] == -robot.vel[nav.RIGHT] != 0


def test_navigator_rejects_bad_params():
    robot = FakeRobot((0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        nav.FuzzyNavigator(robot, {"start": (0, 0, 0)}, robot, lambda: 0)
    with pytest.raises(ValueError):
        make_nav(robot, (1.0, 0.0), defuzz="BOA")
    with pytest.raises(ValueError):
        make_nav(robot, (1.0, 0.0), detour="both")


def test_create_tasks_uses_the_listing_priorities(monkeypatch):
    def Acquire_Sonar_Data(data):
        raise AssertionError("not run here")

    fake_motion = types.ModuleType("controller.motion")
    fake_sonar = types.ModuleType("controller.sonar")
    fake_sonar.Acquire_Sonar_Data = Acquire_Sonar_Data
    monkeypatch.setitem(sys.modules, "controller.motion", fake_motion)
    monkeypatch.setitem(sys.modules, "controller.sonar", fake_sonar)
    monkeypatch.setattr(controller, "motion", fake_motion, raising=False)
    monkeypatch.setattr(controller, "sonar", fake_sonar, raising=False)

    class K:
        now_ns = 0
        created = []

        def OSTaskCreateExt(self, task, prio, name, data=None):
            self.created.append((prio, name, data))

        def OSTimeDlyHMSM(self, h, m, s, ms):
            pass

    k, bb = K(), FakeRobot((0, 0, 0))
    navigator = nav.create_tasks(k, bb, {"target": (1, 1), "start": (0, 0, 0), "defuzz": "COA"})
    assert k.created == [(11, "Acquire_Sonar_Data", bb), (16, "Fuzzy_Navigator", bb)]
    assert navigator.method == "COA" and navigator.hw is fake_motion


# ---- the speed law and the detour -----------------------------------------------------

def test_free_length_is_the_path_before_the_body_meets_a_reading():
    free, side = nav.free_length({**FAR, "Forward": 20.0}, 0.0)
    assert free == pytest.approx(20 * 0.0254, abs=nav.PATH_STEP_M)          # body meets it head-on
    assert side in (-1, 1)
    assert nav.free_length(FAR, 0.0) == (nav.PATH_LOOK_M, 0)                 # nothing heard
    assert nav.free_length({**FAR, "Forward": 20.0}, -40.0)[0] > 0.45         # an arc off it
    assert nav.free_length({**FAR, "Forward": 20.0}, 90.0) == (0.0, 0)       # no forward part
    assert nav.free_length({**FAR, "Rear": 5.0}, 0.0) == (nav.PATH_LOOK_M, 0)  # behind: never met


def test_free_length_places_a_front_contact_at_the_rim_and_sides_as_read():
    assert nav.free_length({**FAR, "Forward": 7.0}, 0.0)[0] < nav.STOP_M     # 6-8 in: at the rim
    assert nav.free_length({**FAR, "Forward": 7.0}, -60.0)[0] < nav.STOP_M   # any arc starts there
    assert nav.free_length({**FAR, "Forward": 9.0}, 0.0)[0] > nav.STOP_M     # 9 in: as read
    beside = {**FAR, "Right": 6.0, "Left": 6.0}                              # a 0.6 m gap, centred
    assert nav.free_length(beside, 0.0) == (nav.PATH_LOOK_M, 0)
    assert nav.free_length({**FAR, "Right_Forward": 4.0}, 0.0)[1] == 1       # met on the right
    assert nav.free_length({**FAR, "Left_Forward": 2.0}, 0.0)[1] == -1      # (at -60 deg: nearer)


def test_speed_factor_ramps_from_stop_to_go():
    assert nav.speed_factor(nav.STOP_M) == 0.0 and nav.speed_factor(0.0) == 0.0
    assert nav.speed_factor(nav.GO_M) == 1.0 and nav.speed_factor(1.0) == 1.0
    assert nav.speed_factor((nav.STOP_M + nav.GO_M) / 2) == pytest.approx(0.5)


def test_free_law_has_no_creep_and_turns_away_from_a_blocker_on_the_spot():
    assert nav.wheel_velocities(0.0, speed=0.01) == (0, 0)                # 0.08 counts: none
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (3.0, 0.0))
    touching = {**FAR, "Forward": 7.0}                                     # front at the rim
    assert n.forward_speed(touching, 0.0) in ((1, -1), (-1, 1))  # spins, never creeps
    assert n.forward_speed(touching, 0.5) in ((1, -1), (-1, 1))
    blocked = [e for e in robot.events if e.get("what") == "path-blocked"]
    assert len(blocked) == 1 and blocked[0]["free_m"] < nav.STOP_M          # once per episode
    assert n.forward_speed(FAR, 0.0) == (8, 8)                   # clear: full speed


def test_way_to_the_target_is_shut_by_its_set_or_by_its_path():
    assert not nav.way_shut(fuzzy.decide(0.0, FAR), FAR)
    ahead = {**FAR, "Forward": 12.0}
    assert nav.way_shut(fuzzy.decide(10.0, ahead), ahead)                  # Forward NEAR 1 at 10
    diag = {**FAR, "Right_Forward": 10.0}               # 10 deg right: the set is open there ...
    d = fuzzy.decide(10.0, diag)
    assert d.disallowed[X == 10.0][0] < nav.DETOUR_LEVEL and nav.way_shut(d, diag)   # ... path not
    assert nav.free_length(diag, 10.0)[0] < nav.DETOUR_OPEN_M
    assert not nav.way_shut(fuzzy.decide(-10.0, diag), diag)
    behind = fuzzy.decide(150.0, FAR)
    assert not nav.way_shut(behind, FAR)                                   # behind: the set only


def test_detour_side_goes_away_from_the_nearer_flank_else_with_cla():
    assert nav.detour_side({**FAR, "Right_Forward": 7.0, "Left": 13.0}, 5.0) == -1
    assert nav.detour_side({**FAR, "Left_Forward": 9.0}, -5.0) == 1
    assert nav.detour_side({**FAR, "Left": 12.0, "Right": 13.0}, -5.0) == -1   # within the margin
    assert nav.detour_side(FAR, 3.0) == 1 and nav.detour_side(FAR, 0.0) == 1


def test_detour_steers_by_cla_on_its_half_of_the_fused_set():
    d = fuzzy.decide(-10.0, {**FAR, "Forward": 10.0}, "CLA")               # box straight ahead
    left, how = nav.detour_steering(d, -1)
    right, _ = nav.detour_steering(d, 1)
    assert how == "cla" and left < -10.0 < right
    half = nav.half_set(d.fused, -10.0, -1)
    assert not half[X > -10.0].any() and left == pytest.approx(fuzzy.defuzz_cla(half))


def test_detour_falls_back_to_the_free_edge_nearest_the_target():
    # target 45 deg right, the printed table sends it to Right (90): nothing left of 45 is desired
    d = fuzzy.decide(45.0, {**FAR, "Right_Forward": 10.0, "Right": 10.0}, "CLA")
    assert fuzzy.defuzz_cla(nav.half_set(d.fused, 45.0, -1)) is None
    angle, how = nav.detour_steering(d, -1)
    assert how == "edge" and angle == pytest.approx(11.0)      # Right_Forward's set under 0.5
    assert d.disallowed[X == angle][0] < nav.DETOUR_LEVEL <= d.disallowed[X == angle + 1][0]


def test_detour_commits_while_the_way_is_shut_and_ends_when_it_opens():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (3.0, 0.0))
    n.begin()
    detours = lambda: [e for e in robot.events if e.get("what") == "detour"]
    robot.distance[:9] = [12, 255, 255, 255, 255, 255, 255, 255, 12]       # the way ahead shut
    n.step()
    assert n.side is not None and len(detours()) == 1
    side = n.side
    robot.distance[:9] = [12, 255, 255, 255, 255, 255, 12, 255, 12]        # now a left flank, too
    n.step()
    assert n.side == side and len(detours()) == 1                          # committed: kept
    robot.distance[:9] = [255] * 9                                         # open again
    n.step()
    assert n.side is None
    robot.distance[:9] = [12, 255, 255, 255, 255, 255, 255, 255, 12]
    n.step()
    assert len(detours()) == 2 and detours()[1]["side"] in ("left", "right")


def test_detour_off_keeps_plain_cla_and_reports_nothing():
    robot = FakeRobot((0.0, 0.0, 0.0))
    n = make_nav(robot, (3.0, 0.0), detour="off")
    n.begin()
    robot.distance[:9] = [12, 255, 255, 255, 255, 255, 255, 255, 12]
    n.step()
    assert n.side is None and not [e for e in robot.events if e.get("what") == "detour"]
    assert n.last_decision.steering == pytest.approx(-33.7, abs=0.2)


def test_box_straight_ahead_on_the_line_is_rounded_on_one_side():
    """The obstacles room's trap in small: a box on the start-target line, printed table."""
    robot = FakeRobot((0.0, 0.0, 0.0), obstacles=[(1.5, 0.0, 0.25)])
    n = make_nav(robot, (3.0, 0.3))
    clearance = run(robot, n, 2000)
    assert n.done and clearance > 0.05
    sides = {e["side"] for e in robot.events if e.get("what") == "detour"}
    assert len(sides) == 1
