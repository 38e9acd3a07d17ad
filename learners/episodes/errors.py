"""The error a user can fix: bad input, not a bug.

`workbench`'s command line prints a `UserError` as one line (exit status 2) and lets every other
exception show its traceback, so an internal shape bug is never mistaken for a typo. Both leaves'
callers import it from here (`learners` never imports `workbench`); `workbench.errors` re-exports it.
Both subclass the builtins they replace, so `except ValueError` / `except FileNotFoundError` still work.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input (a configuration value, an argument, a file's contents) with a message that names the fix."""


class MissingFileError(UserError, FileNotFoundError):
    """An input file or folder that does not exist; the message says how to make it."""


__all__ = ["MissingFileError", "UserError"]
