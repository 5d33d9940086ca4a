"""What a recording guarantees: the same seeded episode recorded twice holds the same data
(``rerun rrd compare`` agrees) under the same recording id, though the files differ byte-wise
(rerun 0.41 gives every chunk and row a time-based id, and the embedded blueprint a random store
id, with no API to set them); another seed gives other data."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader

from marl_aris.cli import main

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "configs" / "paper.yaml")


def _compare(a: Path, b: Path, tmp: Path) -> int:
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp / "xdg"), XDG_DATA_HOME=str(tmp / "xdg"))
    exe = Path(sys.executable).with_name("rerun")
    return subprocess.run(
        [str(exe), "rrd", "compare", str(a), str(b)], env=env, capture_output=True, timeout=60
    ).returncode


def _record(path: Path, seed: int) -> Path:
    assert (
        main(
            [
                "record",
                PAPER,
                "--policy",
                "closed_form",
                "--out",
                str(path),
                "--seed",
                str(seed),
                "--set",
                "scenario.slots=5",
                "--set",
                "scenario.ris_elements=4",
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    return path


def test_a_seeded_episode_recorded_twice_holds_the_same_data(tmp_path, capsys):
    a, b = _record(tmp_path / "a.rrd", 0), _record(tmp_path / "b.rrd", 0)
    other = _record(tmp_path / "c.rrd", 1)
    capsys.readouterr()
    assert _compare(a, b, tmp_path) == 0
    assert _compare(a, other, tmp_path) != 0
    ids = [[e.recording_id for e in RrdReader(p).recordings()] for p in (a, b)]
    assert ids[0] == ids[1] and len(ids[0]) == 1 and "seed_0" in ids[0][0]
    timelines = {t for ch in RrdReader(a).stream() for t in ch.timeline_names}
    assert timelines == {"slot"}  # no wall-clock log_time timeline
