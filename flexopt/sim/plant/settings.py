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
from typing import Any, ClassVar, Mapping, TypeVar

from ...errors import ConfigError
from ...validation import integer, real, shown_key, unknown_key, vector

PLANTS = ("kinematic", "elastica")
SENSORS = ("exact", "shape", "trackers")

_Section = TypeVar("_Section", bound="_Settings")


class _Settings:
    """A section of a problem file as a dataclass: ``from_dict`` validates a mapping of its
    fields, ``to_dict`` gives it back."""

    #: the section's name in a problem file
    SECTION: ClassVar[str]
    #: keys the section no longer takes, each with the key that took its place
    RENAMED: ClassVar[Mapping[str, str]] = {}

    @classmethod
    def from_dict(cls: type[_Section], data: Mapping[str, Any] | None, source: str = "<problem>",
                  section: str | None = None) -> _Section:
        """Validate a mapping; an unknown key, a renamed one or a bad value raises a one-line
        ConfigError naming ``source`` and the field (``plant.density``)."""
        section = section or cls.SECTION
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: {section} must be a mapping, got {data!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key in cls.RENAMED:
                raise ConfigError(f"{source}: {section}.{key}: renamed; use {section}.{cls.RENAMED[key]}")
            if key not in names:
                raise unknown_key(source, f"{section}.{shown_key(key)}", key, names)
        return cls(**{key: cls._value(source, f"{section}.{key}", key, value) for key, value in data.items()})

    @classmethod
    def _value(cls, source: str, field: str, key: str, value: Any) -> Any:
        """The checked value of the field ``key`` (shown as ``field``)."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (tuples as lists): ``from_dict(to_dict())`` gives the same settings."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in dataclasses.asdict(self).items()}


@dataclass
class PlantSettings(_Settings):
    """The simulated robot (the ``elastica`` fields are ignored by the kinematic plant).

    type: "kinematic" or "elastica".
    youngs_modulus: E of the body, Pa (shear modulus E / 3: incompressible).
    density: rho of the body, kg/m^3.
    gravity: acceleration of gravity in the trocar frame, m/s^2 (default 1 g along +y: sideways,
        out of the plane the shipped scenes bend in).
    damping_rate: uniform damping rate of the rod's velocities, 1/s; None = 6 w1, w1 the first
        bending mode of the body as a cantilever of M nominal modules (2 w1 let loaded poses go NaN
        after ~5 s, 6 w1 was stable in every case tried). Not the
        controller's ``damping``, a weight on ||D dq||^2.
    actuator_bending_rate: largest rate at which each module's rest curvature follows the
        command, rad/s per bending coordinate (fast large bends make the rod go NaN whatever the
        time step: 2 rad in 0.3-0.5 s did, in 0.7 s did not). Not the controller's
        ``bending_rate``, the bound it puts on its own steps.
    trocar_stiffness: stiffness of the frictionless ring that holds the body at the port, N/m
        (1e4 held a pose 33 mm off the port to 0.23 mm; keep it well below E A / dl).
    elements_per_module: rod elements per module; None = as many as make an element at most one
        body radius long at full length (5 for the 50 mm modules, 6 for surgical-4's 20 mm).
    time_step: the rod's time step, s; None = 0.8 dl sqrt(rho / E) (dl the rest element length),
        shortened so that the control period is a whole number of steps.
    """

    SECTION: ClassVar[str] = "plant"
    RENAMED: ClassVar[Mapping[str, str]] = {"damping": "damping_rate", "bending_rate": "actuator_bending_rate"}

    type: str = "kinematic"
    youngs_modulus: float = 1.0e6
    density: float = 1100.0
    gravity: tuple[float, float, float] = (0.0, 9.81, 0.0)
    damping_rate: float | None = None
    actuator_bending_rate: float = 2.0
    trocar_stiffness: float = 1.0e4
    elements_per_module: int | None = None
    time_step: float | None = None

    @classmethod
    def _value(cls, source: str, field: str, key: str, value: Any) -> Any:
        if key == "type":
            return _choice(source, field, value, PLANTS)
        if key == "gravity":
            return tuple(float(v) for v in vector(source, field, value, 3))
        if key in ("damping_rate", "time_step", "elements_per_module") and value is None:
            return None
        if key == "elements_per_module":
            return integer(source, field, value, ge=2, le=200)
        return real(source, field, value, gt=0)


@dataclass
class SensingSettings(_Settings):
    """How the controller measures the configuration.

    type: "exact" (the kinematic plant's q; the rod has none), "shape" (the PCC q fitted to the
        backbone measured at every clearance sample) or "trackers" (fitted to the positions of the
        module ends).
    noise: standard deviation of every measured coordinate, m (Gaussian, independent).
    delay: control periods between a measurement and the controller's use of it (a count).
    seed: seed of the noise (an integer).
    """

    SECTION: ClassVar[str] = "sensing"

    type: str = "shape"
    noise: float = 0.0005
    delay: int = 1
    seed: int = 0

    @classmethod
    def _value(cls, source: str, field: str, key: str, value: Any) -> Any:
        if key == "type":
            return _choice(source, field, value, SENSORS)
        if key == "noise":
            return real(source, field, value, ge=0)
        return integer(source, field, value, ge=0, le=10_000 if key == "delay" else None)


#: What a run without a sensing section measures: the kinematic plant's q exactly (the command
#: itself, bit for bit); a rod, which has no q, through shape sensing as SensingSettings().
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


def _choice(source: str, field: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ConfigError(f"{source}: {field} must be one of {', '.join(allowed)}, got {value!r}")
    return value
