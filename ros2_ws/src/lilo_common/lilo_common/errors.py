"""Exceptions for expected failures: the CLI and the nodes report their message, never a traceback."""


class LiloError(Exception):
    """An expected failure with a message that names the file, message or value and what is wrong."""


class DataError(LiloError):
    """A log database, map or dataset on disk is missing, corrupt or lacks a table, column or layer."""


class ConfigError(LiloError):
    """A parameter, preset or configuration value is missing or out of range."""
