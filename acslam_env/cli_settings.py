"""Env settings given on a command line as ``NAME=VALUE`` (``--env`` of ``python -m evaluate``
and ``python -m train``), read one way for both.

VALUE is read as JSON: ``unknown_cost=3`` is 3, ``lidar_noise_std_m=0.01`` 0.01,
``odometry_alphas=[0.1,0.2,0.3,0.4]`` a list, ``NAME=true`` True, ``render_mode=null`` None; a VALUE
that is not JSON stays a string, so ``slam=perfect`` is "perfect" with no quotes needed
(``slam='perfect'`` would be the string "'perfect'", quotes included). The names are not
checked here: the env does that when it is built.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

from acslam_env.errors import ConfigError

__all__ = ["parse_env_settings"]


def parse_env_settings(items: Iterable[str], option: str = "--env") -> dict[str, Any]:
    """``["NAME=VALUE", ...]`` -> {NAME: VALUE}, VALUE read as JSON, else kept as a string.

    Args:
        items: the ``NAME=VALUE`` strings, in order (a name given twice keeps its last value).
        option: the command-line option they came from, for the error message.

    Raises:
        ConfigError: an item with no ``=`` or nothing before it, named in the message.
    """
    settings: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ConfigError(
                f"{option} {item!r}: expected NAME=VALUE, e.g. unknown_cost=3 or slam=perfect"
            )
        try:
            settings[name] = json.loads(text)
        except ValueError:
            settings[name] = text
    return settings
