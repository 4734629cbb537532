"""The project's own error types: bad input, reported as one line by train.py and play.py.

Anything else (a Warp or CUDA error, an out-of-memory, a shape bug) is a bug and keeps its
traceback.
"""


class WarpquadError(Exception):
    """Base of the errors that mean "the input is wrong", not "the code is wrong"."""


class ConfigError(WarpquadError, ValueError):
    """A configuration file, track or override is malformed; the message names the key."""


class CheckpointError(WarpquadError, RuntimeError):
    """A checkpoint is missing, unreadable or does not fit the task."""


class DeviceError(WarpquadError, RuntimeError):
    """The requested device (or torchrun layout) cannot be used on this machine."""


class FieldError(ConfigError):
    """A config field's value is invalid. `key` is the field's path below the object that raised
    it; `schema.from_dict` prefixes the path of that object within the file."""

    def __init__(self, key: str, detail: str) -> None:
        super().__init__(f"invalid value for '{key}': {detail}")
        self.key = key
        self.detail = detail
