"""Argument types shared by several commands."""

from __future__ import annotations

import argparse


def seed(text: str) -> int:
    """A `--seed`: a non-negative integer, as numpy's generators (grains, noise, operators, data splits)
    require; a negative one is refused here rather than deep inside a worker."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer seed (e.g. 0)") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seeds are non-negative integers, got {value}; e.g. 0")
    return value
