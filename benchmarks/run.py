"""Run the benchmarks: `python benchmarks/run.py [--quick] [--only NAME ...] [--out results.json]`.

Each `benchmarks/bench_<name>.py` exposes `run(quick: bool) -> list[dict]`; every dict is one figure:

    {"figure": "physics steps/s, high volume, spoon sweeping", "value": 812.0, "unit": "steps/s",
     "baseline": 190.0, "ratio": 4.27, "goal": ">= 2x real time", "met": True, "notes": "..."}

`baseline` and `ratio` compare against a baseline measured in the same run (never a stored number).
The runner prints a table and writes all figures, with the machine description, as JSON.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def discover() -> dict[str, Path]:
    return {p.stem.removeprefix("bench_"): p for p in sorted(HERE.glob("bench_*.py"))}


def load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def main(argv: list[str] | None = None) -> int:
    benches = discover()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--only", nargs="+", choices=sorted(benches), help="run only these benchmarks")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results.json"))
    args = parser.parse_args(argv)

    figures = []
    for name in args.only or sorted(benches):
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        for fig in load(benches[name]).run(quick=args.quick):
            fig = {"benchmark": name, **fig}
            figures.append(fig)
            print(f"   {fig['figure']}: {fmt(fig.get('value'))} {fig.get('unit', '')}"
                  f"  (baseline {fmt(fig.get('baseline'))}, ratio {fmt(fig.get('ratio'))},"
                  f" goal {fig.get('goal', '-')}, met {fmt(fig.get('met'))})", flush=True)
        print(f"   [{time.perf_counter() - start:.1f} s]")

    header = "| benchmark | figure | value | unit | baseline | ratio | goal | met |"
    print("\n" + header + "\n|" + "---|" * 8)
    for f in figures:
        print(f"| {f['benchmark']} | {f['figure']} | {fmt(f.get('value'))} | {f.get('unit', '')} |"
              f" {fmt(f.get('baseline'))} | {fmt(f.get('ratio'))} | {f.get('goal', '-')} | {fmt(f.get('met'))} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    machine = {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count()}
    args.out.write_text(json.dumps({"machine": machine, "quick": args.quick, "figures": figures}, indent=2))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
