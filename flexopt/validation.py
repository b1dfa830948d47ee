"""Checks shared by every file format and public function: one-line errors that name the field.

Model and problem files are validated field by field against a small schema so that a bad file
is refused with ``<source>: <field> must be ..., got <value>`` and never half-loaded.
"""
from __future__ import annotations

import difflib
import math
import re
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from .errors import ConfigError, InputError

#: YAML 1.2's floats: a number with an exponent without a sign or without a dot (``1e-3``).
_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X)


@lru_cache(maxsize=1)
def _loader() -> type:
    """YAML 1.2's floats on top of PyYAML's 1.1 safe loader: ``1.0e6`` and ``1e-3`` (exponent
    without a sign or without a dot) are numbers, as every file format of ours writes them,
    not strings (PyYAML alone read ``youngs_modulus: 1.0e6`` as the text '1.0e6'). Made at the
    first file read: ``import flexopt`` does not import PyYAML."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
    return Loader


def parse_yaml(text: str) -> Any:
    """``text`` as YAML (safe, with YAML 1.2's floats: ``1e-3`` is a number); yaml.YAMLError
    on bad YAML."""
    import yaml

    return yaml.load(text, Loader=_loader())


def read_yaml(path: Path) -> dict:
    """Read a YAML mapping from ``path``; refuse anything that is not a mapping, in one line."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    import yaml

    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: is not valid YAML{where}") from None
    if data is None:
        raise ConfigError(f"{path}: is empty (expected a mapping of fields)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must hold a mapping of fields, got {type(data).__name__}")
    return data


def shown_key(key: Any) -> str:
    """A user's key as an error message shows it: as is, or quoted when it holds a line break or
    another control character (the error must stay one line)."""
    return key if isinstance(key, str) and key.isprintable() else repr(key)


def check_keys(source: str, data: Mapping[str, Any], required: Iterable[str], optional: Iterable[str],
               prefix: str = "") -> None:
    """Refuse unknown keys (a typo must not be silently ignored), then missing required keys."""
    required = list(required)
    allowed = set(required) | set(optional)
    for key in data:  # first: a mistyped key is why a required one is missing
        if key not in allowed:
            raise unknown_key(source, f"{prefix}{shown_key(key)}", key, allowed)
    for key in required:
        if key not in data:
            raise ConfigError(f"{source}: {prefix}{key} is missing (required): add it")


def unknown_key(source: str, shown: str, key: Any, allowed: Iterable[str]) -> ConfigError:
    """The error for an unknown key: ``<source>: <key>: unknown key; did you mean <closest>?``
    (difflib's closest valid name), or the list of the valid names when none is close."""
    allowed = sorted(allowed)
    close = difflib.get_close_matches(str(key), allowed, n=1) if isinstance(key, str) else []
    hint = f"did you mean {close[0]}?" if close else f"known: {', '.join(allowed)}"
    return ConfigError(f"{source}: {shown}: unknown key; {hint}")


def real(source: str, field: str, value: Any, *, gt: float | None = None, ge: float | None = None,
         le: float | None = None, lt: float | None = None) -> float:
    """A finite real number within the given bounds, or a ConfigError naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{source}: {field} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{source}: {field} must be finite, got {value!r}")
    for bound, ok, word in ((gt, lambda b: value > b, ">"), (ge, lambda b: value >= b, ">="),
                            (lt, lambda b: value < b, "<"), (le, lambda b: value <= b, "<=")):
        if bound is not None and not ok(bound):
            raise ConfigError(f"{source}: {field} must be {word} {bound:g}, got {value:g}")
    return value


def integer(source: str, field: str, value: Any, *, ge: int | None = None, le: int | None = None) -> int:
    """An integer within the given bounds, or a ConfigError naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{source}: {field} must be an integer, got {value!r}")
    if ge is not None and value < ge:
        raise ConfigError(f"{source}: {field} must be >= {ge}, got {value}")
    if le is not None and value > le:
        raise ConfigError(f"{source}: {field} must be <= {le}, got {value}")
    return int(value)


def vector(source: str, field: str, value: Any, length: int) -> np.ndarray:
    """A list of ``length`` finite numbers, or a ConfigError naming ``field``."""
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError(f"{source}: {field} must be a list of {length} numbers, got {value!r}")
    return np.array([real(source, f"{field}[{i}]", v) for i, v in enumerate(value)])


def as_array(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """Convert an API argument to a float array of ``shape`` (None = any size), finite everywhere.

    Raises InputError naming ``name`` on a wrong shape, NaN or inf.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric, got {value!r}") from None
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} must be finite, got NaN or inf at index "
                         f"{tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])}")
    return arr
