"""The docs' picture of the console: serve it on a free port of 127.0.0.1, drive the tip in,
mark a forbidden zone and take the tip to one side as a person would with the handle and the
buttons, and photograph the page in headless Chromium
(Debian's chromium and chromium-driver: ``make chromium``).

    python examples/console_screenshot.py [PROBLEM] [--out docs/img/console.png]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from flexopt.console.browser import chromium, wait_for_view
from flexopt.console.server import Console, free_port
from flexopt.sim import load_problem

#: Where the hand takes the tip after the problem's first target (m): in and to one side.
SIDEWAYS = np.array([0.03, 0.0, 0.09])
#: A place marked forbidden on the other side (m; a sphere of ZONE_RADIUS m), off the way.
ZONE, ZONE_RADIUS = np.array([-0.045, 0.0, 0.09]), 0.01


def reach(console: Console, target: np.ndarray, timeout: float = 60.0) -> None:
    """Move the target and wait (at most ``timeout`` s) until the tip is within 1 mm of it."""
    console.set_target(target)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and np.linalg.norm(console.loop.state().tip - target) > 1e-3:
        time.sleep(0.1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("problem", nargs="?", default="insertion")
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "img" / "console.png"))
    args = p.parse_args()
    with Console(load_problem(args.problem), free_port()) as console, tempfile.TemporaryDirectory() as profile:
        driver = chromium(Path(profile), 1280, 760)
        try:
            driver.get(console.url)
            wait_for_view(driver, timeout=60)
            console.loop.play()
            reach(console, console.loop.home)
            console.set_target(ZONE)
            console.loop.forbid_at_target(ZONE_RADIUS)
            reach(console, SIDEWAYS)
            console.loop.pause()
            console.redraw()
            # viser's note that WebGL runs in software (true here, not on a person's GPU)
            driver.execute_script("document.querySelectorAll('.mantine-Notification-closeButton')"
                                  ".forEach(b => b.click());")
            time.sleep(2.0)
            driver.save_screenshot(args.out)
        finally:
            driver.quit()
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
