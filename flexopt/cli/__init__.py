"""The ``flexopt`` command line (entry point ``flexopt.cli:main``). Errors a user can fix print
as one line and exit with status 2.

One module per command group: robot (a model's kinematics), run (one run and its checkpoints),
batch (compare, montecarlo), files (plot, list, export); options holds what several share,
summary what ``run`` prints, parser the parser and the entry point.
"""
from .parser import build_parser, main
from .options import parse_settings
from .options import parse_value as _parse_value  # noqa: F401  (imported under this name)
from .summary import summary as _summary  # noqa: F401  (imported under this name)

__all__ = ["build_parser", "main", "parse_settings"]
