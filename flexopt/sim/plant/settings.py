"""The ``plant:`` and ``sensing:`` sections of a problem file: plain, saveable dataclasses.

The plant is the simulated robot the controller drives: ``kinematic`` (the controller's own
piecewise-constant-curvature model, exactly as commanded: the default) or ``elastica`` (a
Cosserat rod, flexopt.sim.plant.rod). Sensing is how the controller learns the configuration:
``exact`` (the kinematic plant's q as is), ``shape`` (the PCC configuration fitted to the measured
backbone) or ``trackers`` (fitted to positions measured at the module ends). Units: SI.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from ...errors import ConfigError
from ...validation import integer, real, shown_key, unknown_key, vector

PLANTS = ("kinematic", "elastica")
SENSORS = ("exact", "shape", "trackers")


@dataclass
class PlantSettings:
    """The simulated robot (the ``elastica`` fields are ignored by the kinematic plant).

    type: "kinematic" or "elastica".
    youngs_modulus: E of the body, Pa (shear modulus E / 3: incompressible).
    density: rho of the body, kg/m^3.
    gravity: acceleration of gravity in the trocar frame, m/s^2 (default 1 g along +y: sideways,
        out of the plane the shipped scenes bend in).
    damping: uniform damping rate of the rod's velocities, 1/s; None = 6 w1, w1 the first bending
        mode of the body as a cantilever of M nominal modules (2 w1 let loaded poses go NaN after
        ~5 s, 6 w1 was stable in every case tried: reference notes §10).
    bending_rate: largest rate at which each module's rest curvature follows the command, rad/s
        per bending coordinate (fast large bends make the rod go NaN whatever the time step: 2 rad
        in 0.3-0.5 s did, in 0.7 s did not).
    trocar_stiffness: stiffness of the frictionless ring that holds the body at the port, N/m
        (1e4 held a pose 33 mm off the port to 0.23 mm; keep it well below E A / dl).
    elements_per_module: rod elements per module; None = as many as make an element at most one
        body radius long at full length (5 for the 50 mm modules, 6 for surgical-4's 20 mm).
    time_step: the rod's time step, s; None = 0.8 dl sqrt(rho / E) (dl the rest element length),
        shortened so that the control period is a whole number of steps.
    """

    type: str = "kinematic"
    youngs_modulus: float = 1.0e6
    density: float = 1100.0
    gravity: tuple[float, float, float] = (0.0, 9.81, 0.0)
    damping: float | None = None
    bending_rate: float = 2.0
    trocar_stiffness: float = 1.0e4
    elements_per_module: int | None = None
    time_step: float | None = None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, source: str = "<problem>",
                  section: str = "plant") -> "PlantSettings":
        """Validate a mapping; unknown keys and bad values raise a one-line ConfigError naming
        ``source`` and the field (``plant.density``)."""
        return _from_dict(cls, data, source, section, _plant_value)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping: ``from_dict(to_dict())`` gives the same settings."""
        d = dataclasses.asdict(self)
        d["gravity"] = list(d["gravity"])
        return d


@dataclass
class SensingSettings:
    """How the controller measures the configuration.

    type: "exact" (the kinematic plant's q; the rod has none), "shape" (the PCC q fitted to the
        backbone measured at every clearance sample) or "trackers" (fitted to the positions of the
        module ends).
    noise: standard deviation of every measured coordinate, m (Gaussian, independent).
    delay: control periods between a measurement and the controller's use of it.
    seed: seed of the noise.
    """

    type: str = "shape"
    noise: float = 0.0005
    delay: int = 1
    seed: int = 0

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, source: str = "<problem>",
                  section: str = "sensing") -> "SensingSettings":
        """Validate a mapping; unknown keys and bad values raise a one-line ConfigError naming
        ``source`` and the field (``sensing.noise``)."""
        return _from_dict(cls, data, source, section, _sensing_value)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping: ``from_dict(to_dict())`` gives the same settings."""
        return dataclasses.asdict(self)


#: What a run without a sensing section measures: the kinematic plant's q exactly (today's
#: behaviour, bit for bit); a rod, which has no q, through shape sensing as SensingSettings().
EXACT = SensingSettings(type="exact", noise=0.0, delay=0)


def default_sensing(plant: PlantSettings) -> SensingSettings:
    """The sensing of a run whose problem has no ``sensing`` section."""
    return EXACT if plant.type == "kinematic" else SensingSettings()


def check_pair(source: str, plant: PlantSettings, sensing: SensingSettings) -> None:
    """Refuse a sensing model the plant cannot give, in one line."""
    if sensing.type == "exact" and plant.type != "kinematic":
        raise ConfigError(f"{source}: sensing.type exact needs the kinematic plant (a rod has no PCC "
                          f"configuration to read); use shape or trackers")
    if sensing.type == "exact" and sensing.noise > 0:
        raise ConfigError(f"{source}: sensing.noise applies to measured positions; sensing.type exact "
                          f"reads q as is, so its noise must be 0, got {sensing.noise:g}")


def _plant_value(source: str, field: str, key: str, value: Any) -> Any:
    if key == "type":
        return _choice(source, field, value, PLANTS)
    if key == "gravity":
        return tuple(float(v) for v in vector(source, field, value, 3))
    if key in ("damping", "time_step", "elements_per_module") and value is None:
        return None
    if key == "elements_per_module":
        return integer(source, field, value, ge=2, le=200)
    return real(source, field, value, gt=0)


def _sensing_value(source: str, field: str, key: str, value: Any) -> Any:
    if key == "type":
        return _choice(source, field, value, SENSORS)
    if key == "noise":
        return real(source, field, value, ge=0)
    return integer(source, field, value, ge=0, le=10_000 if key == "delay" else None)


def _from_dict(cls: type, data: Mapping[str, Any] | None, source: str, section: str,
               value_of: Callable[[str, str, str, Any], Any]) -> Any:
    """``cls`` from a mapping whose every key is one of its fields, each checked by
    ``value_of(source, field, key, value)``; a mapping with another key, or not a mapping, is
    refused in one line."""
    if data is None:
        return cls()
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: {section} must be a mapping, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise unknown_key(source, f"{section}.{shown_key(key)}", key, names)
    return cls(**{key: value_of(source, f"{section}.{key}", key, value) for key, value in data.items()})


def _choice(source: str, field: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ConfigError(f"{source}: {field} must be one of {', '.join(allowed)}, got {value!r}")
    return value
