"""The ``carrier:`` section of a model file: which URDF arm holds the shaft, and where.

The arm itself (its Pinocchio kinematics) is flexopt.robot.arm.Arm. Units: SI (m, rad).
"""
from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError
from ..validation import check_keys, real, vector

#: URDFs shipped by example-robot-data, by the name a model file gives.
ARMS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}

#: Default fraction of a joint's URDF velocity limit the controller may use (the rest: for the
#: lag of the real arm's joint controller, which follows a velocity command with some overshoot).
VELOCITY_MARGIN = 0.9
#: Default distance (rad, or m for a prismatic joint) the controller keeps inside a joint's URDF
#: position limits (0.02 rad: about 1 degree).
POSITION_MARGIN = 0.02


def urdf_root() -> Path:
    """The robots folder of the installed example-robot-data (URDFs only, no Python loaders: the
    loaders package pins an older release; the files are found through the distribution)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ConfigError("example-robot-data is not installed (pip install example-robot-data)") from None
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


@dataclass(frozen=True)
class CarrierSpec:
    """The ``carrier:`` section of a model file (SI units).

    arm: a name of :data:`ARMS` or a path to a URDF (resolved; relative paths from the model file).
    flange: the frame that holds the shaft; the shaft runs along its z axis.
    base_position (m), base_rotation (roll, pitch, yaw; rad): the arm's base in the trocar frame.
    shaft_length: rigid shaft from the flange to the first module, m.
    home: joint angles (rad) to start the initial-pose search from; None = the middle of the limits.
    velocity_margin: the fraction of each joint's URDF velocity limit the controller may use, in
        (0, 1]: the rest is left to the lag of the real arm's own joint controller.
    position_margin: how far inside each joint's URDF position limits the controller keeps it, in
        the joint's unit (rad, or m for a prismatic joint), >= 0.
    """

    arm: str
    flange: str
    base_position: tuple[float, float, float]
    base_rotation: tuple[float, float, float]
    shaft_length: float
    home: tuple[float, ...] | None = None
    velocity_margin: float = VELOCITY_MARGIN
    position_margin: float = POSITION_MARGIN

    @classmethod
    def from_dict(cls, data: Any, source: str, relative_to: Path | None = None) -> "CarrierSpec":
        """Validate the mapping; ConfigError naming ``source`` and the field (``carrier.x``)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: carrier must be a mapping (arm, flange, base, shaft_length), got {data!r}")
        check_keys(source, data, ("arm", "flange", "base", "shaft_length"),
                   ("home", "velocity_margin", "position_margin"), prefix="carrier.")
        arm, flange = data["arm"], data["flange"]
        if not isinstance(arm, str) or not arm:
            raise ConfigError(f"{source}: carrier.arm must be one of {', '.join(ARMS)} or a path to a URDF, got {arm!r}")
        if arm not in ARMS:
            path = Path(arm)
            if not path.is_absolute() and relative_to is not None:
                path = relative_to / path
            if not path.is_file():
                raise ConfigError(f"{source}: carrier.arm {arm!r} is neither a shipped arm ({', '.join(ARMS)}) "
                                  "nor a URDF file: give one of those names or the path of a URDF")
            arm = str(path.resolve())
        if not isinstance(flange, str) or not flange:
            raise ConfigError(f"{source}: carrier.flange must be a frame name, got {flange!r}")
        base = data["base"]
        if not isinstance(base, Mapping):
            raise ConfigError(f"{source}: carrier.base must be a mapping {{position, rotation}}, got {base!r}")
        check_keys(source, base, ("position", "rotation"), (), prefix="carrier.base.")
        home = data.get("home")
        return cls(arm, flange, tuple(vector(source, "carrier.base.position", base["position"], 3).tolist()),
                   tuple(vector(source, "carrier.base.rotation", base["rotation"], 3).tolist()),
                   real(source, "carrier.shaft_length", data["shaft_length"], gt=0),
                   None if home is None else tuple(float(v) for v in _home(source, home)),
                   real(source, "carrier.velocity_margin", data.get("velocity_margin", VELOCITY_MARGIN), gt=0, le=1),
                   real(source, "carrier.position_margin", data.get("position_margin", POSITION_MARGIN), ge=0))

    def to_dict(self) -> dict[str, Any]:
        """The model-file mapping (``from_dict(to_dict())`` is the identity)."""
        out = {"arm": self.arm, "flange": self.flange,
               "base": {"position": list(self.base_position), "rotation": list(self.base_rotation)},
               "shaft_length": self.shaft_length}
        if self.home is not None:
            out["home"] = list(self.home)
        # the margins only when not the defaults: a file that does not give them saves as it was
        for key, default in (("velocity_margin", VELOCITY_MARGIN), ("position_margin", POSITION_MARGIN)):
            if getattr(self, key) != default:
                out[key] = getattr(self, key)
        return out

    @property
    def urdf(self) -> Path:
        """The URDF file of the arm."""
        return urdf_root() / ARMS[self.arm] if self.arm in ARMS else Path(self.arm)


def _home(source: str, home: Any) -> list[float]:
    if not isinstance(home, (list, tuple)) or not home:
        raise ConfigError(f"{source}: carrier.home must be a list of joint angles in rad, got {home!r}")
    return [real(source, f"carrier.home[{i}]", v) for i, v in enumerate(home)]
