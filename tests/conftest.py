"""Test-wide settings: on CI (CI=true) hypothesis runs a fixed, derandomized set of examples, so
that a submission's CI result does not depend on the draw; locally every run explores anew.

Ctrl-C is the user's again when the suite was started in the background (``make test &``,
nohup): such a shell starts it with SIGINT ignored, which every child inherits through exec, so
the tests of Ctrl-C during a compile (test_envelope) saw a compiler that ignored it. A Python
handler is reset to the default at exec: the children then die of SIGINT as a foreground run's do.
"""
import os
import signal

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
