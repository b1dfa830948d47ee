"""What several commands share: --set (controller settings), --plant/--plant-set/--sensing-set
(the simulated robot), the envelope check of a scene with them and --controllers."""
from __future__ import annotations

import argparse
from typing import Any, Callable, Sequence

import yaml

from ..errors import ConfigError
from ..validation import parse_yaml

#: ``command(name, help)``: a new subcommand's parser (as flexopt.cli.parser.build_parser makes it).
Command = Callable[[str, str], argparse.ArgumentParser]


def parse_value(text: str) -> Any:
    """A command-line value read as YAML (``5e-3``, ``[0, 0, 1]``); ConfigError if it is not."""
    try:
        return parse_yaml(text)
    except yaml.YAMLError:
        raise ConfigError(f"--set: cannot read the value {text!r}") from None


def parse_settings(pairs: Sequence[str], sweep: bool = False) -> dict[str, Any]:
    """--set key=value (or key=v1,v2,... to sweep) into a mapping of controller settings, each
    value validated here so that a bad one is blamed on the command line (``--set R=abc: ...``),
    not on the problem file (ConfigError). Shared with the benchmark scripts that take --set."""
    from ..control import ControllerSettings

    out: dict[str, Any] = {}
    for pair in pairs:
        key, value = _split("--set", pair)
        if sweep and not value.lstrip().startswith("["):
            out[key] = [parse_value(v) for v in value.split(",")]
        else:
            out[key] = [parse_value(value)] if sweep else parse_value(value)
        for v in out[key] if sweep else [out[key]]:
            ControllerSettings.from_dict({key: v}, source=f"--set {pair}")
    return out


def with_plant(problem: Any, args: argparse.Namespace) -> Any:
    """The problem on the plant and sensing of the command line: --plant TYPE (the problem's
    plant section with that type, e.g. the rod's defaults), --plant-set and --sensing-set
    KEY=VALUE over the problem's sections (flexopt.sim.plant.settings)."""
    from ..sim.plant import PlantSettings, SensingSettings

    if not (args.plant or args.plant_set or args.sensing_set):
        return problem
    plant = problem.plant.to_dict()
    if args.plant:
        plant["type"] = args.plant
    for pair in args.plant_set:
        key, value = _pair("--plant-set", pair)
        plant[key] = value
    sensing = dict(problem.sensing.to_dict()) if problem.sensing is not None else None
    for pair in args.sensing_set:
        key, value = _pair("--sensing-set", pair)
        sensing = {**(sensing or {}), key: value}
    settings = PlantSettings.from_dict(plant, "--plant-set")
    measured = SensingSettings.from_dict(sensing, "--sensing-set") if sensing is not None else None
    return problem.with_plant(settings, measured)


def _split(option: str, pair: str) -> tuple[str, str]:
    """KEY=VALUE of a command-line option as (key, the value's text)."""
    key, sep, value = pair.partition("=")
    if not sep or not key:
        raise ConfigError(f"{option} takes key=value, got {pair!r}")
    return key, value


def _pair(option: str, pair: str) -> tuple[str, Any]:
    key, value = _split(option, pair)
    return key, parse_value(value)


def check_envelope(problem: Any, variants: Sequence[dict[str, Any]], trials: int = 1) -> None:
    """What load_problem checks with the problem's own settings and seeds, with the --set
    variants (the control period) and every trial's seeds (the random tip motions)."""
    from ..control import ControllerSettings
    from ..sim.problem import check_period
    from ..sim.surgeon import check_tip_path

    for v in variants:
        if v:
            settings = ControllerSettings.from_dict({**problem.controller, **v})
            shown = " ".join(f"--set {k}={x}" for k, x in v.items())
            check_period(f"{problem.source} with {shown}", problem.dt, problem.feedback_gain, settings, problem.robot)
    for trial in range(1, trials):
        check_tip_path(problem.with_seed_offset(trial))


def controller_names(text: str) -> list[str]:
    """--controllers a,b,c: names checked against the known controllers."""
    from ..control import CONTROLLERS

    names = [c.strip() for c in text.split(",") if c.strip()]
    for c in names:
        if c not in CONTROLLERS:
            raise ConfigError(f"--controllers: unknown controller {c!r}; choose from {', '.join(CONTROLLERS)}")
    if not names:
        raise ConfigError("--controllers: name at least one controller")
    return names


def plant_options(p: argparse.ArgumentParser) -> None:
    """Add --plant, --plant-set and --sensing-set (read by :func:`with_plant`) to a command."""
    p.add_argument("--plant", choices=("kinematic", "elastica"),
                   help="the simulated robot: the controller's PCC model (kinematic) or a Cosserat rod "
                        "(elastica: 1e6 Pa, 1 g sideways, shape sensing with 0.5 mm noise and one period "
                        "of delay unless the problem or --plant-set/--sensing-set say otherwise)")
    p.add_argument("--plant-set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a plant setting, e.g. gravity=[0,0,0] (repeatable; README: Plants)")
    p.add_argument("--sensing-set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a sensing setting, e.g. noise=0 (repeatable; README: Plants)")
