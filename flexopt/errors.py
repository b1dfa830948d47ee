"""The one exception hierarchy of flexopt.

Every error flexopt raises on purpose derives from :class:`FlexoptError`, so a script can catch
them all with one ``except``; the command-line tool prints such an error as a single line and exits
with status 2.
"""
from __future__ import annotations


class FlexoptError(Exception):
    """Base class of every error raised by flexopt."""


class ConfigError(FlexoptError, ValueError):
    """A model, problem or settings file (or dict) is missing a field or holds a bad value.

    The message names the source, the field and the offending value, e.g.
    ``models/x.yaml: rest_length must be > 0, got -1``.
    """


class InputError(FlexoptError, ValueError):
    """An argument passed to the API has the wrong shape or holds NaN/inf; the message names it."""


class SolverError(FlexoptError, RuntimeError):
    """A numerical solver could not be set up (unknown or unavailable backend)."""


class PlantError(FlexoptError, RuntimeError):
    """The simulated plant failed (a rod that went NaN or blew up): the run stops before the
    controller sees the bad state; the message says when and which setting to change."""


class ZoneWarning(UserWarning):
    """A forbidden zone lies on the surgeon's scripted tip path or covers the robot's start pose:
    the controller will stop the tip at its boundary (or, not told the zone, let it in)."""
