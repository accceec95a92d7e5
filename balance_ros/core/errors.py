"""The one exception module of balance_ros: every error the package raises on bad input."""


class BalanceError(Exception):
    """Base class of every balance_ros error."""


class ModelError(BalanceError):
    """A robot model (URDF) is missing, malformed or inconsistent."""


class ConfigError(BalanceError):
    """A configuration file or parameter is invalid."""


class TableError(BalanceError):
    """A gain table file is malformed or does not match its model."""


class EquilibriumError(BalanceError):
    """No zero-torque equilibrium exists for a push within the joint limits."""


class BagError(BalanceError):
    """A bag is missing, malformed, or lacks a required topic or type."""
