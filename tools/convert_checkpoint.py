"""Write a learners checkpoint again in the other file format: `.pt` (torch.save) <-> `.safetensors`.

    python tools/convert_checkpoint.py runs/demo/lstm.pt docs/results/X/models/lstm.safetensors
    python tools/convert_checkpoint.py IN.pt              # IN.safetensors beside it

The same dict (weights, config, normaliser, calibration, provenance, ensemble members, feature bank), checked as
the loaders check it before writing and after reading the new file back; prints the weights' fingerprint, the same
in both (docs/learners.md, "Checkpoints"). The source is left in place: remove it yourself once the copy is used.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learners.checkpoint import convert_checkpoint  # noqa: E402
from learners.episodes.errors import UserError  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/convert_checkpoint.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("src", type=Path, help="the checkpoint to convert (.pt or .safetensors)")
    parser.add_argument("dst", type=Path, nargs="?",
                        help="the file to write (default: SRC with the other format's suffix)")
    args = parser.parse_args(argv)
    dst = args.dst or args.src.with_suffix(".pt" if args.src.suffix == ".safetensors" else ".safetensors")
    if dst.resolve() == args.src.resolve():
        print(f"python tools/convert_checkpoint.py: error: {dst} is the source itself: give another name",
              file=sys.stderr)
        return 2
    try:
        fingerprint = convert_checkpoint(args.src, dst)
    except UserError as err:
        print(f"python tools/convert_checkpoint.py: error: {err}", file=sys.stderr)
        return 2
    print(f"{args.src} -> {dst}: fingerprint {fingerprint}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
