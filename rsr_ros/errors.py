"""Errors the command line turns into one-line messages and exit codes."""


class RsrError(Exception):
    """Base class: ``exit_code`` is what ``rsr`` exits with, the message is one line."""

    exit_code = 2


class UsageError(RsrError):
    """Bad input from the user: a malformed p, an unknown domain, a bad argument (exit 2)."""


class ConfigError(UsageError, ValueError):
    """A config file is missing a key or has a value of the wrong type or range (exit 2)."""


class BundleError(UsageError, ValueError):
    """A strategy bundle is malformed; the message names the offending field (exit 2)."""


class Unrealizable(RsrError):
    """The specification is unrealizable: the environment wins from an initial state (exit 1)."""

    exit_code = 1


class VerificationError(RsrError):
    """An independent check failed (a strategy or switched loop violates φ) (exit 1)."""

    exit_code = 1
