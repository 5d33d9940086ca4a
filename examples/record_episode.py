"""Record episodes to rerun from Python, then look inside the files.

Records one episode of the closed-form baseline on the paper config, and one episode of random
actions on a scale-out layout (four cells on a line, two ARIS), then lists each file's entities
with ``rerun.chunk.RrdReader``. Open a file with ``marl-aris play FILE.rrd`` (or ``--web``).

Usage::

    python examples/record_episode.py [--out recordings]

The same from the command line::

    marl-aris record configs/paper.yaml --policy closed_form --out recordings/paper.rrd
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rerun.chunk import RrdReader

from baselines import ClosedFormPolicy, RandomPolicy
from marl_aris.config import load_config
from marl_aris.record import record_episodes

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def describe(path: Path) -> None:
    """Print each entity of a recording: whether it has static data, and its rows on ``slot``."""
    static: set[str] = set()
    slots: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.startswith("/__"):  # recording properties
            continue
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            slots[chunk.entity_path] = slots.get(chunk.entity_path, 0) + chunk.num_rows
    print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
    for entity in sorted(static | set(slots)):
        kinds = (["static"] if entity in static else []) + (
            [f"{slots[entity]} slots"] if entity in slots else []
        )
        print(f"  {entity:32s} {', '.join(kinds)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="recordings", help="output folder (default: recordings)")
    args = ap.parse_args()
    out = Path(args.out)

    paper = load_config(PAPER)
    files, stats = record_episodes(paper, ClosedFormPolicy(), out / "paper_closed_form.rrd", run_name="paper")
    print(f"closed form on the paper config: episode reward {stats.reward[0]:.1f}")
    describe(files[0])

    line = load_config(
        PAPER,
        {"scenario.layout": "line", "scenario.num_cells": 4, "scenario.num_uavs": 2, "scenario.slots": 100},
    )
    files, stats = record_episodes(line, RandomPolicy(), out / "line_random.rrd", run_name="line")
    print(f"random actions, 4 cells and 2 ARIS: episode reward {stats.reward[0]:.1f}")
    describe(files[0])
    print(f"play with: marl-aris play {files[0]}")


if __name__ == "__main__":
    main()
