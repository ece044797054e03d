"""The project's exceptions: one base class, and the standard type each error also is."""


class ACSlamError(Exception):
    """Base class of every error raised by acslam-env."""


class ConfigError(ACSlamError, ValueError):
    """A setting is unknown or outside its allowed range."""


class MapFileError(ACSlamError, ValueError):
    """A map file is missing or malformed; the message names the file and the problem."""


class ActionError(ACSlamError, ValueError):
    """An action is out of range, or given for an agent that does not exist."""


class MapFileNotFoundError(ACSlamError, FileNotFoundError):
    """A map file (yaml or image) does not exist; the message names the path."""
