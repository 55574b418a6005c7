"""Headless Debian chromium driven by selenium: the harness of the replay page tests.

`python -m tests.browser TRACE.jsonl OUT.png` writes the README's screenshot of the page
(the same driver and options as the tests).
"""

from __future__ import annotations

import contextlib
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

CHROMIUM = ("chromium", "chromium-browser")
DRIVER = ("chromedriver", "chromium-driver")


def find(names: tuple[str, ...]) -> str | None:
    for name in names:
        path = shutil.which(name) or (f"/usr/bin/{name}" if Path(f"/usr/bin/{name}").exists()
                                      else None)
        if path:
            return path
    return None


def available() -> bool:
    """Are selenium, chromium and its driver installed?"""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return False
    return find(CHROMIUM) is not None and find(DRIVER) is not None


@contextlib.contextmanager
def chromium(width: int = 1280, height: int = 860) -> Iterator[Any]:
    """A headless chromium with a fresh profile, no network chatter, browser logs on."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="gridbt-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = find(CHROMIUM) or "chromium"
    for arg in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--disable-extensions",
                f"--user-data-dir={profile}", f"--window-size={width},{height}"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(find(DRIVER) or "chromedriver"), options=opts)
    try:
        driver.set_page_load_timeout(30)
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def script_errors(driver: Any) -> list[str]:
    """Severe browser console entries (uncaught exceptions, failed loads)."""
    return [e["message"] for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def screenshot(page: Path, out: Path, tick_fraction: float = 0.45) -> None:
    """Open the page, move the timeline to a fraction of the run, save a small PNG."""
    from selenium.webdriver.common.by import By
    with chromium(1200, 880) as driver:
        driver.get(page.resolve().as_uri())
        slider = driver.find_element(By.ID, "timeline")
        k = round(int(slider.get_attribute("max")) * tick_fraction)
        driver.execute_script("arguments[0].value = arguments[1];"
                              "arguments[0].dispatchEvent(new Event('input'));", slider, k)
        png = driver.get_screenshot_as_png()
    from io import BytesIO

    from PIL import Image

    # 128 colours: the page is flat colours and text, and the README's copy stays small
    Image.open(BytesIO(png)).convert("RGB").quantize(colors=128).save(out, optimize=True)


def main(argv: list[str]) -> int:
    from gridbt.telemetry.replay.page import write_page
    from gridbt.telemetry.replay.run import load_trace

    trace, out = Path(argv[0]), Path(argv[1])
    page = out.with_suffix(".html")
    write_page(load_trace(trace), page)
    screenshot(page, out)
    page.unlink()
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
