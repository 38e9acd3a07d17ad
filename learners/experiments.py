"""The paper's experiment names as data selections.

A name is ``<DCAE data>_<LSTM data>`` (section V-C, Table I):

* the DCAE part lists bowl positions as ``A<n>`` tokens or ``A<n>-A<m>`` ranges, concatenated
  (``A1``, ``A1A4``, ``A1-A7``); a trailing ``r`` adds the planner's extra images (experiment 3);
* the LSTM part lists positions as ``s<n>`` tokens or ``s<n>-s<m>`` ranges (``s1``, ``s1s4``); a trailing
  ``g`` adds every generated demonstration (`workbench generate`: recorded scoops moved to other bowl
  positions), and ``grid`` is ``s1-s7g``, the LSTM over the grid (not a name of the paper's).

``A1-A7r_s1s4`` therefore trains the DCAE on the demonstrations at s1..s7 plus every planner image
episode, and the LSTM on the demonstrations at s1 and s4; ``A1-A7r_grid`` the same DCAE, and the LSTM on
s1..s7 and every generated episode. Demonstrations are the episodes whose ``source`` is ``teleop``,
``scripted`` or ``replay``; the planner's images are those whose ``source`` is ``planner``; generated ones
``generated``. No torch here: the CLI parses names before it imports anything heavy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from learners.data import EpisodeFilter
from learners.episodes.errors import UserError

DEMONSTRATION_SOURCES: tuple[str, ...] = ("teleop", "scripted", "replay")
PLANNER_SOURCE = "planner"
GENERATED_SOURCE = "generated"
GRID = "grid"  # the LSTM part standing for s1-s7g

_TOKEN = re.compile(r"(?P<a>{p}\d+)(?:-(?P<b>{p}\d+))?")


@dataclass(frozen=True)
class ExperimentSpec:
    """The data selections an experiment name stands for.

    Attributes:
        name: the name as given, e.g. ``"A1-A7r_s1s4"``.
        dcae_positions: bowl positions of the demonstrations the DCAE is trained on (``"s1"`` ...).
        dcae_planner_images: whether the planner's image episodes are added (the ``r`` suffix).
        lstm_positions: bowl positions of the demonstrations the LSTM is trained on.
        lstm_generated: whether every generated demonstration is added to them (the ``g`` suffix, ``grid``).
    """

    name: str
    dcae_positions: tuple[str, ...]
    dcae_planner_images: bool
    lstm_positions: tuple[str, ...]
    lstm_generated: bool = False

    def dcae_filters(self, sources: tuple[str, ...] = DEMONSTRATION_SOURCES) -> tuple[EpisodeFilter, ...]:
        """Filters (combined with OR) selecting the DCAE's training episodes."""
        filters = [EpisodeFilter(positions=self.dcae_positions, sources=sources)]
        if self.dcae_planner_images:
            filters.append(EpisodeFilter(sources=(PLANNER_SOURCE,)))
        return tuple(filters)

    def lstm_filters(self, sources: tuple[str, ...] = DEMONSTRATION_SOURCES) -> tuple[EpisodeFilter, ...]:
        """Filters (combined with OR) selecting the LSTM's training episodes."""
        generated = (EpisodeFilter(sources=(GENERATED_SOURCE,)),) if self.lstm_generated else ()
        return (EpisodeFilter(positions=self.lstm_positions, sources=sources), *generated)


def _positions(part: str, letter: str, name: str) -> tuple[str, ...]:
    pattern = re.compile(_TOKEN.pattern.format(p=letter))
    out: list[str] = []
    pos = 0
    while pos < len(part):
        match = pattern.match(part, pos)
        if not match:
            raise UserError(
                f"experiment name {name!r}: cannot read {part[pos:]!r}; write positions as "
                f"{letter}<n> or {letter}<n>-{letter}<m>, e.g. 'A1-A7r_s1s4', 'A1A4_s1s4' or 'A1-A7r_grid'"
            )
        first = int(match["a"][1:])
        last = int(match["b"][1:]) if match["b"] else first
        if last < first:
            raise UserError(f"experiment name {name!r}: range {match[0]!r} runs backwards; write "
                             f"{letter}{last}-{letter}{first}")
        for n in range(first, last + 1):
            if f"s{n}" not in out:
                out.append(f"s{n}")
        pos = match.end()
    if not out:
        raise UserError(f"experiment name {name!r}: no positions in {part!r}")
    return tuple(out)


def parse_experiment(name: str) -> ExperimentSpec:
    """Parse an experiment name such as ``A1-A7r_s1s4`` (see the module docstring).

    Raises:
        ValueError: the name does not follow the grammar; the message shows the expected form.
    """
    text = name.strip()
    if text.count("_") != 1:
        raise UserError(f"experiment name {name!r}: expected '<DCAE data>_<LSTM data>' with one '_', "
                         f"e.g. 'A1-A7r_s1s4'")
    dcae_part, lstm_part = text.split("_")
    planner = dcae_part.endswith("r")
    if planner:
        dcae_part = dcae_part[:-1]
    if lstm_part == GRID:
        lstm_part = "s1-s7g"
    generated = lstm_part.endswith("g")
    if generated:
        lstm_part = lstm_part[:-1]
    return ExperimentSpec(
        name=text,
        dcae_positions=_positions(dcae_part, "A", name),
        dcae_planner_images=planner,
        lstm_positions=_positions(lstm_part, "s", name),
        lstm_generated=generated,
    )
