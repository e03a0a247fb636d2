"""The project's own exception types.

Every error a user can cause (a bad key, a bad value, a singular wheel layout, an
unreadable preset) is an :class:`OmnitunerError` whose message names what is wrong,
so the CLI and the dashboard can show it as one line.
"""


class OmnitunerError(Exception):
    """Base class of every error omnituner raises on purpose."""


class ConfigError(OmnitunerError, ValueError):
    """A configuration field is unknown, of the wrong type, or out of range."""


class SingularLayoutError(ConfigError):
    """The wheel layout cannot produce every planar motion (B = P̂ᵀ is rank deficient)."""


class PresetError(OmnitunerError):
    """A preset file cannot be read, parsed or validated."""


class ExportError(OmnitunerError):
    """A preset cannot be written in the asked format (bad node name, non-finite value)."""


class LogError(OmnitunerError):
    """A robot log cannot be used: missing column, bad value, wrong rate, unknown topic."""


class BudgetError(ConfigError):
    """A simulation would take more integration steps than one simulation may."""
