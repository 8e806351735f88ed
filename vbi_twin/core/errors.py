"""Typed exceptions of the twin's core."""

from typing import Any


class VbiError(Exception):
    """Base class of every error the twin raises on purpose."""


class ConfigError(VbiError, ValueError):
    """
    A configuration value is missing, of the wrong type or out of range.

    The message names the key, the offending value and what is allowed.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        shown = key if str(key).isprintable() else repr(key)
        super().__init__(f'{shown} = {value!r}: expected {allowed}')


class DivergenceError(VbiError, RuntimeError):
    """The time integration produced a non-finite state."""


class ResultError(VbiError, RuntimeError):
    """A run finished but its result means nothing (no steps, or a non-finite 1+IM)."""


class UnphysicalResponseError(DivergenceError):
    """
    The response left the range a bridge can have, so the run stopped.

    Attributes
    ----------
    t : float
        Time (s) of the first step beyond the bound.
    value, bound : float
        The offending response and the bound it exceeded (same unit, e.g. m).

    """

    def __init__(self, message: str, t: float, value: float, bound: float) -> None:
        self.t = t
        self.value = value
        self.bound = bound
        super().__init__(message)
