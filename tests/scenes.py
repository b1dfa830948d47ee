"""A short scene of every tip-path segment kind, shared by the tests that run whole simulations."""
from __future__ import annotations


def short_scene(name: str, depth: float, durations: tuple[float, float, float, float],
                random_count: int) -> dict:
    """stiff-flop-2 at dt = 20 ms beside one sphere: in to ``depth`` (m), explore, random motions,
    cut and retract; ``durations`` (s) of the first four segments."""
    to, explore, random, cut = durations
    return {
        "name": name, "robot": "stiff-flop-2", "dt": 0.02,
        "obstacles": [{"type": "sphere", "center": [0.06, 0.0, 0.08], "radius": 0.02}],
        "tip_path": [{"to": [0.0, 0.0, depth], "duration": to},
                     {"explore": {"amplitude": 0.01, "cycles": 1}, "duration": explore},
                     {"random": {"count": random_count, "radius": 0.01, "seed": 3}, "duration": random},
                     {"cut": {"direction": [1, 0, 0], "amplitude": 0.005, "cycles": 1}, "duration": cut},
                     {"retract": {"speed": 0.05}}],
    }
