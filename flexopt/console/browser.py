"""The console in headless Chromium through Selenium, for the tests and the docs' screenshot:
Debian's ``chromium`` and ``chromium-driver`` (``make chromium``), WebGL in software.

Headless Chromium has no GPU; with ``--use-angle=swiftshader --enable-unsafe-swiftshader``
WebGL runs on SwiftShader and three.js (viser's renderer) draws the scene, where the older
``--disable-gpu --use-gl=swiftshader`` leaves viser's "WebGL unavailable" page.
"""
from __future__ import annotations

import io
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FlexoptError

FLAGS = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--ignore-gpu-blocklist", "--disable-dev-shm-usage", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--no-default-browser-check")

#: The largest canvas of the page (viser's 3-D view), and whether it holds a live WebGL context
#: (three.js made it; asking again for its kind returns that one).
CANVAS_JS = """
const canvases = [...document.querySelectorAll('canvas')];
if (!canvases.length) return null;
const c = canvases.reduce((a, b) => (a.width * a.height >= b.width * b.height ? a : b));
const gl = c.getContext('webgl2') || c.getContext('webgl');
return {width: c.width, height: c.height, webgl: gl !== null && !gl.isContextLost(),
        renderer: gl ? gl.getParameter(gl.RENDERER) : ''};
"""


def chromium(user_data_dir: Path, width: int = 1280, height: int = 800) -> Any:
    """A Selenium driver of headless Chromium with a window of width x height px and a fresh
    profile in ``user_data_dir``; a FlexoptError naming the install if it is missing."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or driver is None:
        raise FlexoptError("chromium and chromedriver are needed: apt-get install chromium chromium-driver "
                           "(make chromium)")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--window-size={width},{height}")
    options.add_argument(f"--user-data-dir={user_data_dir}")
    return webdriver.Chrome(options=options, service=Service(executable_path=driver))


def canvas_pixels(driver: Any) -> np.ndarray:
    """The 3-D view's pixels (H, W, 3) in [0, 1], from a screenshot of its canvas element."""
    from matplotlib.image import imread
    from selenium.webdriver.common.by import By

    canvases = driver.find_elements(By.TAG_NAME, "canvas")
    largest = max(canvases, key=lambda c: c.size["width"] * c.size["height"])
    return imread(io.BytesIO(largest.screenshot_as_png), format="png")[..., :3]


def coloured_share(pixels: np.ndarray, tolerance: float = 0.08) -> float:
    """The share of ``pixels`` (H, W, 3) that differ from the most common colour (the
    background) by more than ``tolerance`` in some channel: 0 for a blank view."""
    flat = pixels.reshape(-1, 3)
    colours, counts = np.unique(np.round(flat, 2), axis=0, return_counts=True)
    background = colours[np.argmax(counts)]
    return float(np.mean(np.any(np.abs(flat - background) > tolerance, axis=1)))


def wait_for_view(driver: Any, timeout: float = 30.0) -> dict[str, Any]:
    """Wait (at most ``timeout`` s) until the page's 3-D canvas exists with a WebGL context and
    has drawn something; what CANVAS_JS says of it, with ``coloured`` (coloured_share)."""
    from selenium.common.exceptions import TimeoutException

    deadline, info = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        try:
            info = driver.execute_script(CANVAS_JS)
            if info and info["webgl"] and info["width"] > 0:
                info["coloured"] = coloured_share(canvas_pixels(driver))
                if info["coloured"] > 0.01:
                    return info
        except TimeoutException:  # a renderer slow to answer on a loaded machine: ask again
            pass
        time.sleep(0.5)
    raise FlexoptError(f"the console's 3-D view did not render within {timeout:.0f} s: {info}")
