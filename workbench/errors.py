"""The errors a user can fix (`UserError`, `MissingFileError`), defined in the data-contract leaf.

They live in `learners.episodes.errors` so that `learners` can raise them without importing the
workbench; `workbench` code imports them from here.
"""

from learners.episodes.errors import MissingFileError, UserError

__all__ = ["MissingFileError", "UserError"]
