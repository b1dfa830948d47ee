"""Robot descriptions: the plain, saveable data that defines a flexible robot (``models/*.yaml``).

A :class:`RobotSpec` holds every number of a model file, validated; kinematics are built from it by
:class:`flexopt.robot.Robot`. Units: metres and radians.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..data import shipped_dir
from ..errors import ConfigError
from ..units import allow_large, check_robot_lengths
from ..validation import check_keys, integer, read_yaml, real
from .actuation import ActuationSpec
from .arm import load_arm
from .carrier import CarrierSpec

REQUIRED = ("name", "modules", "rest_length", "radius", "max_elongation", "max_bending",
            "nominal_elongation", "insertion", "pivot")
OPTIONAL = ("description", "carrier", "allow_large", "actuation")
#: Fields of the ideal carrier, which a model with a carrier arm does not have (its joints move
#: the shaft, within the URDF's limits).
IDEAL_CARRIER_FIELDS = ("insertion", "pivot")
#: Module counts a model file may have: the range the controllers are built and tested for
#: (README, "Robot models"; one module has no body to control, more than 8 are untested).
MODULES = (2, 8)


@dataclass(frozen=True)
class RobotSpec:
    """A multi-module extensible continuum robot on a trocar carrier (paper §3.2).

    Attributes (SI units):
        name: model name.
        modules: number M of soft modules.
        rest_length: L0 of each module, m.
        radius: body radius, m.
        max_elongation: module length L is in [L0, (1 + max_elongation) L0].
        max_bending: largest bending angle |theta| of one module, rad.
        nominal_elongation: the desired length is L0 (1 + nominal_elongation) (paper §5: 40 %).
        insertion: (min, max) signed position of the base of module 1 along the carrier axis, m
            (negative: outside the patient); None with a carrier arm.
        pivot: largest tilt of the carrier axis about the trocar point, rad; None with an arm.
        description: free text.
        carrier: the arm that holds the shaft (:class:`flexopt.robot.carrier.CarrierSpec`), or None
            for the ideal pivot and insertion.
        allow_large: lengths implausible in metres are accepted (:mod:`flexopt.units`); without
            it a model written in millimetres is refused.
        actuation: each module's chambers or tendons
            (:class:`flexopt.robot.actuation.ActuationSpec`), or None: the module's arc parameters
            are commanded directly, within the box of max_elongation and max_bending.
    """

    name: str
    modules: int
    rest_length: float
    radius: float
    max_elongation: float
    max_bending: float
    nominal_elongation: float
    insertion: tuple[float, float] | None
    pivot: float | None
    description: str = ""
    carrier: CarrierSpec | None = None
    allow_large: bool = False
    actuation: ActuationSpec | None = None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<robot>",
                  relative_to: Path | None = None) -> "RobotSpec":
        """Validate a mapping of model fields; raise ConfigError naming source, field and value
        (a URDF path of ``carrier.arm`` is relative to ``relative_to``). A carrier arm that
        cannot put the shaft on the trocar axis at the start is refused here."""
        on_arm = isinstance(data, Mapping) and "carrier" in data
        if on_arm:
            for key in IDEAL_CARRIER_FIELDS:
                if key in data:
                    raise ConfigError(f"{source}: {key}: not a field of a model with a carrier arm (the arm's "
                                      "joints move the shaft, within the URDF's limits): remove it")
        required = [k for k in REQUIRED if not (on_arm and k in IDEAL_CARRIER_FIELDS)]
        check_keys(source, data, required, OPTIONAL)
        name = data["name"]
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
        max_elong = real(source, "max_elongation", data["max_elongation"], gt=0)
        ins = None if on_arm else _range(source, data["insertion"])
        description = data.get("description", "")
        if not isinstance(description, str):
            raise ConfigError(f"{source}: description must be a string, got {description!r}")
        spec = cls(
            name=name,
            modules=integer(source, "modules", data["modules"], ge=MODULES[0], le=MODULES[1]),
            rest_length=real(source, "rest_length", data["rest_length"], gt=0),
            radius=real(source, "radius", data["radius"], gt=0),
            max_elongation=max_elong,
            max_bending=real(source, "max_bending", data["max_bending"], gt=0, le=2 * 3.141592653589793),
            nominal_elongation=real(source, "nominal_elongation", data["nominal_elongation"], ge=0,
                                    le=max_elong),
            insertion=ins,
            pivot=None if on_arm else real(source, "pivot", data["pivot"], ge=0, lt=3.141592653589793 / 2),
            description=description,
            carrier=CarrierSpec.from_dict(data["carrier"], source, relative_to) if on_arm else None,
            allow_large=allow_large(source, data),
            actuation=(ActuationSpec.from_dict(data["actuation"], source, float(data["radius"]))
                       if "actuation" in data else None),
        )
        check_robot_lengths(source, spec)
        if spec.actuation is not None and not spec.actuation.strain[0] <= spec.nominal_elongation <= spec.actuation.strain[1]:
            lo, hi = spec.actuation.strain
            raise ConfigError(f"{source}: actuation.strain [{lo:g}, {hi:g}] must hold nominal_elongation "
                              f"{spec.nominal_elongation:g} (a straight module's actuators are as long as it): "
                              "widen the range")
        # the paper's start (Robot.initial_configuration): tip at the trocar, body outside, so
        # the base sits at -M L_nominal, which the carrier must reach
        start = -spec.modules * spec.rest_length * (1 + spec.nominal_elongation)
        if on_arm:
            load_arm(spec.carrier, source).initial_joints(-start, source)
            return spec
        lo, hi = ins
        if start < lo - 1e-12:
            raise ConfigError(f"{source}: insertion[0] must be <= {start:.4g} m (the body, {spec.modules} modules "
                              f"at nominal length, starts outside the patient with its tip at the trocar), "
                              f"got {lo:g}")
        if start > hi + 1e-12:
            raise ConfigError(f"{source}: insertion[1] must be >= {start:.4g} m (the start: the body outside, "
                              f"tip at the trocar), got {hi:g}")
        return spec

    def to_dict(self) -> dict[str, Any]:
        """The model-file mapping of this spec (``from_dict(to_dict())`` is the identity)."""
        d = dataclasses.asdict(self)
        if self.carrier is None:
            d["insertion"] = list(self.insertion)
            del d["carrier"]
        else:
            d["carrier"] = self.carrier.to_dict()
            del d["insertion"], d["pivot"]
        if not d["description"]:
            del d["description"]
        if not d["allow_large"]:
            del d["allow_large"]
        if self.actuation is None:
            del d["actuation"]
        else:
            d["actuation"] = self.actuation.to_dict()
        return d


def _range(source: str, ins: Any) -> tuple[float, float]:
    """The insertion range [min, max] (m) of the ideal carrier."""
    if not isinstance(ins, (list, tuple)) or len(ins) != 2:
        raise ConfigError(f"{source}: insertion must be a list [min, max] in m, got {ins!r}")
    lo = real(source, "insertion[0]", ins[0])
    return lo, real(source, "insertion[1]", ins[1], gt=lo)


def models_dir() -> Path:
    """The folder of the shipped model files (``models/`` of the source tree, installed as data)."""
    return shipped_dir("models")


def available_models() -> list[str]:
    """Names of the shipped robot models."""
    return sorted(p.stem for p in models_dir().glob("*.yaml"))


def resolve_model_path(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    """A shipped model name (which must exist) or a path (relative to ``relative_to`` if given) -> its file."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text or "\\" in text:
        path = Path(text)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        return path  # a path: read_yaml reports a missing file or a folder as such
    path = models_dir() / f"{text}.yaml"
    if path.is_file():
        return path
    raise ConfigError(f"unknown robot model {text!r}: give a path to a model file or one of "
                      f"{', '.join(available_models())}")


def load_spec(name_or_path: str | Path, relative_to: Path | None = None) -> RobotSpec:
    """Load and validate a model file by shipped name or path."""
    path = resolve_model_path(name_or_path, relative_to)
    return RobotSpec.from_dict(read_yaml(path), source=_display(path), relative_to=path.parent)


def _display(path: Path) -> str:
    """Show a shipped model as ``models/NAME.yaml``, any other file as given."""
    try:
        return f"models/{path.resolve().relative_to(models_dir().resolve())}"
    except ValueError:
        return str(path)
