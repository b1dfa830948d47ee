"""Test-wide settings.

Hypothesis runs a fixed, derandomized set of examples by default (the profile "fixed"): every run
tries the same examples, so that a result does not depend on the draw, and a failure prints the
blob that reproduces it. ``pytest --hypothesis-profile explore`` draws anew on every run (and
keeps failing examples in .hypothesis/) to look for new counterexamples.

Ctrl-C is the user's again when the suite was started in the background (``make test &``,
nohup): such a shell starts it with SIGINT ignored, which every child inherits through exec, so
the tests of Ctrl-C during a compile (test_envelope) saw a compiler that ignored it. A Python
handler is reset to the default at exec: the children then die of SIGINT as a foreground run's do.
"""
import signal

from hypothesis import settings

settings.register_profile("fixed", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile("fixed")
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
