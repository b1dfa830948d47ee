"""``flexopt list``: what ships with flexopt, one item a line."""
from __future__ import annotations


def _first_line(text: str, width: int = 90) -> str:
    """The first sentence of ``text``, cut to ``width`` characters."""
    line = " ".join(text.split()).split(". ")[0].rstrip(".")
    return line if len(line) <= width else line[:width - 3].rstrip() + "..."


def print_listing(what: str) -> None:
    """Print the shipped problems or robot models, the controller settings with their defaults, or
    the controllers, one a line."""
    if what == "problems":
        from .sim.problem import available_problems, problem_path, read_yaml

        for name in available_problems():
            data = read_yaml(problem_path(name))
            print(f"{name:18} {data.get('robot', '?'):14} {_first_line(str(data.get('description', '')))}")
    elif what == "robots":
        from .robot import available_models, load_spec

        for name in available_models():
            spec = load_spec(name)
            print(f"{name:14} {spec.modules} modules, L0 {spec.rest_length * 1e3:g} mm, radius "
                  f"{spec.radius * 1e3:g} mm")
    elif what == "settings":
        import dataclasses

        from .control import ControllerSettings

        for f in dataclasses.fields(ControllerSettings):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            print(f"{f.name:18} {default}")
    else:
        from .control import CONTROLLERS

        for name, cls in CONTROLLERS.items():
            print(f"{name:8} {_first_line(cls.__doc__ or '')}")
