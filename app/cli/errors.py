"""Errors a sub-command raises for bad command-line input (exit code 2, no traceback)."""


class UsageError(ValueError):
    """Bad arguments or input files given on the command line."""
