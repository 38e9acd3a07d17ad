"""A progress bar over simulated seconds, for work whose length is simulated time: a run, a recording.

    bar = SimTimeBar("recording scripted/s3", total_s=60.0)   # at most 60 s; a scoop ends sooner
    ... bar.update_to(t) from a hook ...
    bar.close()

Nothing may run silently for more than a few seconds (a scoop with a video takes 20-40 s of wall time);
tqdm writes to stderr, so the lines a command prints on stdout stay as they are. `disable=True` (or a
non-interactive caller that passes it) shows nothing.
"""

from __future__ import annotations


class SimTimeBar:
    """tqdm over simulated seconds: "DESC: 3.2 of at most 12 s simulated [00:07]"."""

    def __init__(self, desc: str, total_s: float, disable: bool = False):
        from tqdm import tqdm

        self._bar = tqdm(total=float(total_s), desc=desc, unit="sim s", disable=disable, leave=False,
                         bar_format="{desc}: {n:.1f} of at most {total:.0f} s simulated [{elapsed}]")
        self._shown = 0.0

    def update_to(self, t: float) -> None:
        """Advance to simulated time `t` (s); calls in between display updates are cheap."""
        step = min(float(t), self._bar.total) - self._shown
        if step > 0:
            self._bar.update(step)
            self._shown += step

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> SimTimeBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
