"""Exception types of huygens_ros: every error a user can cause has one of these."""

from __future__ import annotations


class HuygensError(Exception):
    """Base class of every error huygens_ros raises on purpose."""


class ParameterError(HuygensError, ValueError):
    """A parameter is outside its valid range; the message names both."""

    def __init__(self, name: str, value: object, valid: str) -> None:
        self.name = name
        self.value = value
        self.valid = valid
        super().__init__(f"parameter '{name}' = {value!r} is invalid: must be {valid}")


class ConfigError(HuygensError):
    """A configuration file cannot be read or does not have the expected layout."""


class SimulationError(HuygensError):
    """The simulation was asked to do something out of causal order."""


class BagError(HuygensError):
    """A bag does not exist, is not a rosbag2 MCAP bag, is truncated or holds unknown types."""


class ForeignMessageError(HuygensError):
    """A message on the rig's topics that none of the run's nodes can have sent."""
