"""Where the shipped robot models and problems live.

In the source tree they are the top-level ``models/`` and ``problems/`` folders; a regular
(non-editable) install copies them into this package as ``flexopt/data/models`` and
``flexopt/data/problems`` (see pyproject.toml).
"""
from __future__ import annotations

from pathlib import Path


def shipped_dir(kind: str) -> Path:
    """The folder of shipped ``models`` or ``problems``."""
    installed = Path(__file__).resolve().parent / kind
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / kind
