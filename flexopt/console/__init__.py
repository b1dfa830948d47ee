"""A browser console for a person (``flexopt console PROBLEM --port P``): the scene in 3-D, a
handle that moves the tip target, play, pause, reset, the controller, live readouts.

:mod:`.loop` is the simulation alone (a plain class, no browser); :mod:`.scene` and
:mod:`.panel` draw it with viser; :mod:`.server` serves both; :mod:`.browser` opens it in
headless Chromium (the tests, the docs' screenshot). viser is imported only by the server.
"""
from .loop import ConsoleLoop, ConsoleState, ModuleReadout

__all__ = ["ConsoleLoop", "ConsoleState", "ModuleReadout"]
