"""Where the library's messages go while a `workbench` command runs: the console, as plain lines.

Library code says what it is doing through module loggers (`logging.getLogger(__name__)`, so under
`workbench.` and `learners.`) rather than `print`, so that a program using it can silence, filter or
capture them with the standard `logging` configuration. A command shows their INFO lines and above on
stdout with nothing added, as they were printed before: the README's console examples and the tests
that read a command's output see the same text. Progress bars stay on stderr (tqdm, `workbench.progress`).
"""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Iterator

LIBRARY_LOGGERS = ("workbench", "learners")


@contextlib.contextmanager
def console_logging() -> Iterator[None]:
    """Show the library loggers' INFO messages and above on stdout for the duration of the block.

    The handler writes to `sys.stdout` as it is when the block starts (a test's captured output, a pipe) and
    is removed afterwards, with the loggers' levels restored, so commands run one after another in the same
    process (tests) do not print each line twice.
    """
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    loggers = [logging.getLogger(name) for name in LIBRARY_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.removeHandler(handler)
            logger.setLevel(level)
