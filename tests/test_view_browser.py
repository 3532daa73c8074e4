"""The view page in a real browser: Debian's Chromium, headless, driven by Selenium through
Debian's chromedriver (/usr/bin/chromedriver: Selenium never downloads a driver). Live: the page
loads, the robot moves between two screenshots, pause stops virtual time, a fault switch fires a
fault that summary.json lists. Replay: the slider shows trajectory.csv's pose at its time.

Without Chromium the tests fail in CI (CI=1; .ci/run installs it) and skip elsewhere with the
install command."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@pytest.fixture(scope="module")
def browser():
    missing = [p for p in (CHROMIUM, DRIVER) if not os.access(p, os.X_OK)]
    if missing:
        why = f"{', '.join(missing)} missing (apt-get install -y chromium chromium-driver)"
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000", "--disable-extensions", "--no-first-run"):
        opts.add_argument(arg)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


def until(what, timeout: float = 30.0, every: float = 0.1):
    deadline = time.monotonic() + timeout
    while True:
        got = what()
        if got:
            return got
        assert time.monotonic() < deadline, f"timed out waiting for {what.__doc__ or what}"
        time.sleep(every)


def text(driver, element_id: str) -> str:
    return driver.find_element("id", element_id).text


@pytest.fixture(scope="module")
def live_run(tmp_path_factory, browser):
    """A wander run watched live, and what the page showed of it."""
    out = tmp_path_factory.mktemp("view") / "live"
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "MISSION=wander", "ROOM=obstacles",
                          "UNTIL=7", "SPEED=2", "VIEW=1", "PAUSED=1", f"OUT={out}"], cwd=ROOT,
                         text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = {}
    try:
        until(lambda: (out / "attach.json").exists())
        view = json.loads((out / "attach.json").read_text())["view"]
        browser.get(view)
        until(lambda: text(browser, "state") == "paused")
        seen["paused_at"] = float(text(browser, "t"))
        browser.find_element("id", "resume").click()
        until(lambda: float(text(browser, "t")) > 2.5)              # driving by now
        seen["shot1"], seen["pose1"] = browser.get_screenshot_as_png(), text(browser, "pose")
        t1 = float(text(browser, "t"))
        until(lambda: float(text(browser, "t")) > t1 + 1.0)
        seen["shot2"], seen["pose2"] = browser.get_screenshot_as_png(), text(browser, "pose")
        browser.find_element("id", "pause").click()
        until(lambda: text(browser, "state") == "paused")
        time.sleep(0.3)                                   # the last update before the pause
        seen["held_from"] = float(text(browser, "t"))
        time.sleep(1.5)
        seen["held_to"] = float(text(browser, "t"))
        box = browser.find_element("css selector", 'input.fault[data-wire="motor-left"][data-kind="stall"]')
        box.click()
        until(lambda: (out / "faults.toml").exists())
        until(lambda: box.is_selected())
        browser.find_element("id", "resume").click()
        until(lambda: text(browser, "state") == "ended", timeout=60)
        seen["events_shown"] = text(browser, "events")
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    seen["returncode"] = p.returncode
    return out, seen


def test_live_page_shows_the_robot_moving_and_pause_holds_virtual_time(live_run):
    out, seen = live_run
    assert seen["paused_at"] == 0.0                      # PAUSED=1: nothing ran before resume
    assert seen["pose1"] != seen["pose2"], "the robot did not move between the screenshots"
    assert seen["shot1"] != seen["shot2"]
    assert seen["held_from"] == seen["held_to"] > 2.5   # paused: virtual time stands still
    assert seen["returncode"] in (0, 1)                  # until, or a collision in wander


def test_fault_switch_fires_a_fault_listed_in_summary(live_run):
    out, seen = live_run
    summary = json.loads((out / "summary.json").read_text())
    fault = next(f for f in summary["faults"] if f["wire"] == "motor-left")
    assert fault["kind"] == "stall" and fault["fired"] and fault["count"] > 0
    assert fault["first_t"] >= seen["held_to"]           # from where the run stood, not before
    assert summary["inputs"]["FAULTS"] == str((out / "faults.toml").resolve())
    assert "fault" in seen["events_shown"]


def test_replay_slider_shows_the_trajectory_pose_at_its_time(live_run, browser):
    out, _ = live_run
    with open(out / "trajectory.csv") as fh:
        rows = {r["t"]: r for r in csv.DictReader(fh)}
    p = subprocess.Popen([sys.executable, "-m", "wire.view", str(out)], cwd=ROOT, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = p.stdout.readline()
        assert line.startswith("view: http://127.0.0.1:"), line + p.stderr.read()
        browser.get(line.split()[1])
        until(lambda: text(browser, "state") == "replay")
        for t in ("3.0", "5.2"):
            browser.execute_script("const s = document.getElementById('slider'); s.value = arguments[0];"
                                   "s.dispatchEvent(new Event('input'));", t)
            r = rows[t]
            assert text(browser, "pose") == f"x={r['x']} y={r['y']} heading={r['heading_deg']}"
            assert text(browser, "t") == f"{float(t):.3f}"
            assert text(browser, "behaviour") == r["behaviour"]
    finally:
        p.terminate()
        p.communicate(timeout=10)
