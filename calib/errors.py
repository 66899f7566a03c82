"""Errors that are the user's input, not a bug: commands turn them into exit code 1."""

from __future__ import annotations

from calib.config.errors import ConfigError, ConfigErrors

__all__ = ["InputError", "ConfigError", "ConfigErrors"]


class InputError(ValueError):
    """Bad input that is not a config file (a missing image, a bad option value, too few views)."""
