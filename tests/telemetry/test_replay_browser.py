"""The replay page in a real browser: headless Debian chromium driven by selenium."""

from __future__ import annotations

import contextlib
import io
import time

import py_trees
import pytest

from gridbt.cli import main as cli
from tests import browser
from tests.conftest import mission_path

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not browser.available(),
                       reason="needs selenium, chromium and chromium-driver (.ci/run installs"
                              " them)"),
]

LAB = mission_path("lab_a_to_i")
CATCH_ERRORS = """
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message)));
window.addEventListener('unhandledrejection', e => window.__errors.push(String(e.reason)));
"""


@pytest.fixture(scope="module")
def lab_page(tmp_path_factory):
    """The lab mission run with --trace, replayed to one HTML file."""
    py_trees.blackboard.Blackboard.clear()
    d = tmp_path_factory.mktemp("browser")
    trace, page = d / "lab.jsonl", d / "lab.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["run", LAB, "--trace", str(trace), "--json"]) == 0
    assert cli.main(["replay", str(trace), "-o", str(page)]) == 0
    return page


def state(driver) -> dict:
    return driver.execute_script("""
        const r = document.getElementById('robot');
        const active = document.querySelector('#tree .node.active');
        return {tick: Number(document.body.dataset.tick),
                active: document.getElementById('active').textContent,
                treeActive: active ? active.textContent : null,
                status: document.getElementById('run-status').textContent,
                x: Number(r.dataset.x), y: Number(r.dataset.y),
                events: document.querySelectorAll('#events li:not(.future)').length,
                allEvents: document.querySelectorAll('#events li').length,
                goal: [...document.querySelectorAll('#tree .node')]
                        .find(e => e.textContent === 'At goal I?').dataset.status};
    """)


def test_page_in_chromium_scrubs_plays_and_shows_the_run(lab_page, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    with browser.chromium() as driver:
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": CATCH_ERRORS})
        driver.get(lab_page.resolve().as_uri())
        start = state(driver)
        # nothing was fetched: scripts, styles and data are all in the file
        assert driver.execute_script(
            "return performance.getEntriesByType('resource').length") == 0
        assert start["tick"] == 0 and start["active"] == "Follow line A→D"
        assert start["treeActive"] == "Follow line A→D" and start["status"] == "RUNNING"
        assert start["goal"] == "INVALID" and 0 < start["events"] < start["allEvents"]

        slider = driver.find_element(By.ID, "timeline")
        slider.send_keys(Keys.END)  # drag the timeline to the end, as a person would
        end = state(driver)
        assert end["tick"] == int(slider.get_attribute("max"))
        assert end["active"] != start["active"]
        assert end["status"] == "SUCCESS" and end["goal"] == "SUCCESS"
        assert end["events"] == end["allEvents"]
        assert (end["x"], end["y"]) != (start["x"], start["y"])
        assert end["x"] == pytest.approx(2000, abs=60) and end["y"] == pytest.approx(2000, abs=60)

        driver.find_element(By.ID, "step-back").click()
        assert state(driver)["tick"] == end["tick"] - 1

        slider.send_keys(Keys.HOME)
        driver.find_element(By.ID, "speed").send_keys("16")
        driver.find_element(By.ID, "play").click()
        deadline = time.monotonic() + 5
        while state(driver)["tick"] < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        driver.find_element(By.ID, "play").click()  # pause
        paused = state(driver)
        assert paused["tick"] >= 20 and driver.find_element(By.ID, "play").text == "Play"
        time.sleep(0.3)
        assert state(driver)["tick"] == paused["tick"]
        assert paused["y"] > start["y"]  # driving north from A

        shot = tmp_path / "page.png"
        driver.save_screenshot(str(shot))
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert driver.execute_script("return window.__errors") == []
        assert browser.script_errors(driver) == []


def test_a_stop_missions_finished_legs_are_drawn_done_in_chromium(tmp_path):
    """lab_three_stops (C, G, A; no re-plan): at the end of the timeline the page draws the
    first two legs as done and the last as current, none as abandoned; mid-way through the
    second leg, one done and one current."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    py_trees.blackboard.Blackboard.clear()
    trace, page = tmp_path / "stops.jsonl", tmp_path / "stops.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(["run", mission_path("lab_three_stops"), "--trace", str(trace),
                         "--json"]) == 0
    assert cli.main(["replay", str(trace), "-o", str(page)]) == 0
    count = """return Object.fromEntries(['current', 'done', 'abandoned'].map(
                   c => [c, document.querySelectorAll('#routes .route.' + c).length]));"""
    with browser.chromium() as driver:
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": CATCH_ERRORS})
        driver.get(page.resolve().as_uri())
        slider = driver.find_element(By.ID, "timeline")
        slider.send_keys(Keys.END)
        assert driver.execute_script(count) == {"current": 1, "done": 2, "abandoned": 0}
        # back to the middle of the run: the second leg (to G) is being driven
        routes = driver.execute_script(
            "return JSON.parse(document.getElementById('run-data').textContent).routes"
            ".map(r => r[0])")
        mid = (routes[1] + routes[2]) // 2
        driver.execute_script("const s = document.getElementById('timeline');"
                              f"s.value = {mid}; s.dispatchEvent(new Event('input'));")
        assert int(driver.execute_script("return Number(document.body.dataset.tick)")) == mid
        assert driver.execute_script(count) == {"current": 1, "done": 1, "abandoned": 0}
        assert driver.execute_script("return window.__errors") == []
