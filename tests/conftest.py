"""Test-wide settings: on CI (CI=true) hypothesis runs a fixed, derandomized set of examples, so
that a submission's CI result does not depend on the draw; locally every run explores anew."""
import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
