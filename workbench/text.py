"""Numbers and counts in printed lines: no negative zero, no "1 episodes", coordinates rounded alike.

    plural(1, "episode") -> "1 episode";  plural(3, "trial") -> "3 trials"
    fixed(-0.0001, 3) -> "0.000" (not "-0.000");  xy_m([0.46999836, 0.0519916]) -> "(0.470, 0.052) m"
"""

from __future__ import annotations

from collections.abc import Sequence


def plural(n: int, word: str, many: str | None = None) -> str:
    """`n word` with the word in the plural unless n is 1 (`many` for irregular plurals)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def fixed(value: float, digits: int) -> str:
    """`value` with `digits` decimals; a value that rounds to zero prints without a minus sign."""
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def xy_m(point: Sequence[float], digits: int = 3) -> str:
    """A table position in metres: "(0.470, 0.052) m"."""
    return "(" + ", ".join(fixed(float(v), digits) for v in point) + ") m"


__all__ = ["fixed", "plural", "xy_m"]
