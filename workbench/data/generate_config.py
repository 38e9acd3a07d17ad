"""What `workbench generate` makes (`GenerateConfig`), its tasks and their results: the types the runner
(`workbench.data.generate`) and its worker (`workbench.data.generate_cell`) share, in a module of their own so
that neither imports the other's."""

from __future__ import annotations

from dataclasses import dataclass, field

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.errors import UserError
from workbench.planning.retarget_timing import MAX_STRETCH, SLOWDOWN
from workbench.sim.layout import BOWL_NAMES, VOLUMES

BOTH = "both"


@dataclass(frozen=True)
class GenerateTask:
    key: str
    position: str
    bowl: str
    volume: str
    seed: int


@dataclass(frozen=True)
class GenerateConfig:
    """What `workbench generate` makes.

    Args:
        sources: episode files holding the demonstrations to transform (their successes are the sources).
        out: the episode file to write (shards in ``<out>.parts/``).
        positions: target bowl positions: s1..s7, grid_I_J, gridNxN_I_J or xy_X_Y (metres).
        repetitions: episodes per position and bowl/volume combination.
        bowl, volume: "yellow"/"green", "high"/"low", or "both" (every combination at every position).
        seed: the generation seed (each episode's derives from it and its key).
        rate_hz: the recording rate, Hz (the sources' is the usual choice).
        slowdown: how much slower than demonstrated the retargeted scoop is played (`planning.retarget_timing.SLOWDOWN`,
            1.75, chosen for the open-loop retarget policy through the stiff servo; generation goes through the
            bilateral controller: a screening of 12 tasks kept 12 at 1.25 as at 1.75, 1 grain fewer a scoop, 14 %
            less time an attempt). At most `planning.retarget_timing.MAX_STRETCH`.
    """

    sources: tuple[str, ...]
    out: str
    positions: tuple[str, ...]
    repetitions: int = 1
    bowl: str = BOTH
    volume: str = BOTH
    seed: int = 0
    rate_hz: float = DEFAULT_RATE_HZ
    slowdown: float = SLOWDOWN

    def __post_init__(self) -> None:
        from workbench.sim.cell import CellConfig
        from workbench.sim.layout import position_cell

        if not self.sources:
            raise UserError("give at least one demonstrations file to transform (--from DEMOS.h5)")
        if not self.positions:
            raise UserError("give at least one target position (--positions grid_3_4,xy_0.55_0.05)")
        if not 1.0 <= self.slowdown <= MAX_STRETCH:
            raise UserError(f"--slowdown must be in [1, {MAX_STRETCH:g}] (the demonstrated time law played that many "
                            f"times slower; got {self.slowdown:g}); the default is {SLOWDOWN:g}")
        if self.repetitions < 1:
            raise UserError(f"repetitions must be at least 1 (got {self.repetitions})")
        if self.bowl not in (*BOWL_NAMES, BOTH):
            raise UserError(f"unknown bowl {self.bowl!r}: use {', '.join(BOWL_NAMES)} or both")
        if self.volume not in (*VOLUMES, BOTH):
            raise UserError(f"unknown volume {self.volume!r}: use {', '.join(VOLUMES)} or both")
        for position in self.positions:  # off the table, into an arm's base, or no known form: refused now
            for bowl in BOWL_NAMES:
                CellConfig(bowl=bowl, **position_cell(position))

    def combinations(self) -> list[tuple[str, str]]:
        bowls = BOWL_NAMES if self.bowl == BOTH else (self.bowl,)
        volumes = VOLUMES if self.volume == BOTH else (self.volume,)
        return [(b, v) for b in bowls for v in volumes]

    def tasks(self) -> list[GenerateTask]:
        from workbench.data.collection import key_seed

        out = []
        for position in self.positions:
            for bowl, volume in self.combinations():
                for rep in range(self.repetitions):
                    key = f"generated/{position}/{bowl}/{volume}/{rep:02d}"
                    out.append(GenerateTask(key, position, bowl, volume, key_seed(key, self.seed)))
        return out


@dataclass
class GeneratedResult:
    """One task's outcome: ``status`` "kept" or the reason it was rejected; the source it came from."""

    key: str
    position: str
    bowl: str
    volume: str
    status: str
    source: str = ""
    reason: str = ""
    grains: int = 0
    peak_force: float = 0.0
    frames: int = 0
    seconds: float = 0.0
    skipped: bool = False
    retarget: dict = field(default_factory=dict)


def env_args(config: GenerateConfig) -> dict:
    """The output file's env_args (the run and every worker open the same store)."""
    from workbench.data.env_args import env_args_from_cell
    from workbench.sim.cell import CellConfig

    return env_args_from_cell(CellConfig(), rate_hz=config.rate_hz, source="generated", generation_seed=config.seed)
