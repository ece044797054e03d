"""The errors of loading and running a trained model (``policies.rl``), in a module of their own
so that every model format's loader can raise them."""

from __future__ import annotations

from acslam_env.errors import ACSlamError

__all__ = ["ModelFileError", "ModelFileNotFoundError", "ModelMismatchError"]


class ModelFileNotFoundError(ACSlamError, FileNotFoundError):
    """The model file does not exist; the message names the path."""


class ModelFileError(ACSlamError, ValueError):
    """The file is not a model this coordinator can run; the message says why."""


class ModelMismatchError(ACSlamError, ValueError):
    """The model's spaces do not fit the env; the message names what differs."""
