"""How a setting of ``EnvConfig`` is declared and checked.

``setting(default, doc, unit, lo, hi, ...)`` is a dataclass field whose metadata holds the
setting's documentation, unit and allowed values; ``check_setting`` raises a ``ConfigError``
that names the setting and what is allowed; ``plain_value`` turns NumPy scalars, arrays and
paths into the plain values a config stores.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import field
from typing import Any

import numpy as np

from acslam_env.errors import ConfigError

__all__ = ["check_setting", "plain_value", "setting"]


def setting(
    default: Any,
    doc: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple | None = None,
    optional: bool = False,
    choices_each: tuple | None = None,
    inf_ok: bool = False,
    empty_ok: bool = False,
):
    return field(
        default=default,
        metadata={
            "doc": doc,
            "unit": unit,
            "lo": lo,
            "hi": hi,
            "choices": choices,
            "optional": optional,
            "choices_each": choices_each,
            "inf_ok": inf_ok,
            "empty_ok": empty_ok,
        },
    )


def check_setting(name: str, value: Any, default: Any, meta: Mapping[str, Any]) -> None:
    if value is None:
        if meta["optional"]:
            return
        raise ConfigError(f"setting {name!r} may not be None")
    choices, lo, hi = meta["choices"], meta["lo"], meta["hi"]
    if meta["choices_each"] is not None:
        allowed = meta["choices_each"]
        if (
            not isinstance(value, (tuple, list))
            or not (value or meta["empty_ok"])
            or not all(v in allowed for v in value)
        ):
            some = "any" if meta["empty_ok"] else "one or more"
            raise ConfigError(
                f"setting {name!r} is {value!r}; give {some} of: {', '.join(allowed)}"
            )
        return
    if choices is not None:
        # Every choice is a string: anything else (an array, a list) is wrong, not compared.
        if not isinstance(value, str) or value not in choices:
            raise ConfigError(f"setting {name!r} is {value!r}; allowed: {', '.join(choices)}")
        return
    if name == "map":
        if not isinstance(value, str) or not value:
            raise ConfigError(f"setting 'map' must be a preset name or a yaml path, got {value!r}")
        return
    if name == "start_poses":
        if not isinstance(value, (tuple, list)):
            raise ConfigError(
                f"setting 'start_poses' must be a sequence of (x, y, yaw) poses "
                f"[m, m, rad], got {value!r}"
            )
        for i, pose in enumerate(value):
            if (
                not isinstance(pose, (tuple, list))
                or len(pose) != 3
                or not all(is_finite_number(v) for v in pose)
            ):
                raise ConfigError(
                    f"start_poses[{i}] must be (x, y, yaw) of finite numbers, "
                    f"got {short_repr(pose)}"
                )
        return
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"setting {name!r} must be True or False, got {short_repr(value)}")
        return
    if meta["inf_ok"] and is_number(value) and value == math.inf:
        return  # +inf: allowed beyond the finite range (the message below says so)
    values = value if isinstance(default, tuple) else (value,)
    if isinstance(default, tuple) and (
        not isinstance(values, (tuple, list)) or len(values) != len(default)
    ):
        raise ConfigError(f"setting {name!r} needs {len(default)} values, got {value!r}")
    wants_int = (isinstance(default, int) and not isinstance(default, bool)) or name == "map_seed"
    for v in values:
        if wants_int and not (isinstance(v, int) and not isinstance(v, bool)):
            raise ConfigError(f"setting {name!r} must be an integer, got {v!r}")
        # An integer setting takes any int; a real one a number that is finite as a float
        # (an int beyond the float range would overflow in the simulation's arithmetic).
        if not wants_int and not is_finite_number(v):
            kind = "a finite number or inf" if meta["inf_ok"] else "a finite number"
            raise ConfigError(f"setting {name!r} must be {kind}, got {short_repr(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ConfigError(
                f"setting {name!r} is {short_repr(v)}; allowed range: "
                f"[{lo}, {'inf' if hi is None else hi}]"
                + (" or inf" if meta["inf_ok"] and hi is not None else "")
            )


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_finite_number(v: Any) -> bool:
    """A number (not a bool) that is finite as a float."""
    if not is_number(v):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an int beyond the float range
        return False


def short_repr(v: Any, limit: int = 60) -> str:
    """``repr(v)``, shortened in the middle beyond ``limit`` characters (a 400-digit int)."""
    text = repr(v)
    return text if len(text) <= limit else f"{text[: limit // 2]}...{text[-limit // 4 :]}"


def plain_value(value: Any, default: Any) -> Any:
    """A setting's value with NumPy scalars and arrays made plain Python numbers and tuples,
    so a value from a NumPy sweep (``np.int64(3)``, ``np.arange(...)``) is checked and stored
    like the Python one, and a path (``os.PathLike``) a ``str``; anything else is returned as
    given, to be checked."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        return value.item()
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and (isinstance(default, tuple) or default is None):
        # Sequences are stored as tuples (start_poses as a tuple of tuples), so a config hashes.
        return tuple(plain_value(v, ()) for v in value)
    return value
