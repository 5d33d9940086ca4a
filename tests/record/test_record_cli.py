"""``marl-aris record`` and ``marl-aris play``: the issue's acceptance check, naming, errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from marl_aris.cli import main
from marl_aris.cli import record as record_cli
from marl_aris.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "configs" / "paper.yaml")


def rerun_cli(*args: str, tmp: Path) -> subprocess.CompletedProcess:
    """Run the ``rerun`` CLI with its config and data folders in ``tmp`` (not the home folder)."""
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp / "xdg_config"), XDG_DATA_HOME=str(tmp / "xdg_data"))
    exe = Path(sys.executable).with_name("rerun")
    return subprocess.run([str(exe), *args], env=env, capture_output=True, text=True, timeout=60)


def test_record_paper_closed_form(tmp_path, capsys):
    """`record configs/paper.yaml --policy closed_form`, read back: valid file, blueprint,
    Points3D, LineStrips3D, Scalars, BarChart, static geometry, >= 250 slot rows."""
    out = tmp_path / "paper.rrd"
    assert main(["record", PAPER, "--policy", "closed_form", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert rerun_cli("rrd", "verify", str(out), tmp=tmp_path).returncode == 0
    reader = RrdReader(out)
    assert len(reader.blueprints()) == 1
    archetypes, static, slot_rows = set(), set(), {}
    for ch in reader.stream():
        names = ch.to_record_batch().column_names
        archetypes.update(n.split(":")[0] for n in names if ":" in n)
        if ch.is_static:
            static.add(ch.entity_path)
        if "slot" in ch.timeline_names:
            slot_rows[ch.entity_path] = slot_rows.get(ch.entity_path, 0) + ch.num_rows
    assert {"Points3D", "LineStrips3D", "Scalars", "BarChart"} <= archetypes
    assert {"/world/bs", "/world/cells", "/world/users/center", "/world/obstacles"} <= static
    assert min(slot_rows.values()) >= 250 and slot_rows["/phases/uav_0"] == 250
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".rrd"] == ["paper.rrd"]


def test_record_several_episodes(tmp_path):
    out = tmp_path / "sub" / "ep.rrd"
    argv = [
        "record",
        PAPER,
        "--policy",
        "hover_random_ps",
        "--out",
        str(out),
        "--episodes",
        "2",
        "--set",
        "scenario.slots=4",
    ]
    assert main(argv) == 0
    files = sorted((tmp_path / "sub").iterdir())
    assert [f.name for f in files] == ["ep_ep000.rrd", "ep_ep001.rrd"]
    names = []
    for f in files:
        for ch in RrdReader(f).stream():
            if ch.entity_path == "/__properties":
                names += ch.to_record_batch().column("RecordingInfo:name").to_pylist()[0]
    assert names == ["paper/hover_random_ps/episode_000", "paper/hover_random_ps/episode_001"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--out", "x.txt"], "must end in .rrd"),
        (["--out", "x.rrd", "--episodes", "0"], "--episodes must be >= 1"),
        (["--out", "x.rrd", "--policy", "nope"], "is not known"),
        (["--out", "x.rrd", "--set", "scenario.slotz=3"], "slotz"),
    ],
)
def test_record_bad_input(tmp_path, capsys, argv, message):
    argv = [a.replace("x.", str(tmp_path / "x.")) for a in argv]
    policy = [] if "--policy" in argv else ["--policy", "random"]
    assert main(["record", PAPER, *policy, *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_record_missing_source(tmp_path, capsys):
    assert (
        main(["record", str(tmp_path / "none.yaml"), "--policy", "random", "--out", str(tmp_path / "x.rrd")])
        == 2
    )
    assert "does not exist" in capsys.readouterr().err


def test_play_missing_file(tmp_path, capsys):
    assert main(["play", str(tmp_path / "missing.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("marl-aris play: error:") and "does not exist" in err
    assert err.count("\n") == 1


def tiny_recording(path: Path) -> Path:
    assert (
        main(
            [
                "record",
                str(PAPER),
                "--policy",
                "random",
                "--out",
                str(path),
                "--set",
                "scenario.slots=2",
                "--set",
                "scenario.ris_elements=4",
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    return path


def test_play_refuses_a_corrupt_or_truncated_recording(tmp_path, capsys):
    good = tiny_recording(tmp_path / "good.rrd")
    capsys.readouterr()
    (tmp_path / "garbage.rrd").write_text("garbage")
    (tmp_path / "cut.rrd").write_bytes(good.read_bytes()[:1000])
    for name in ("garbage.rrd", "cut.rrd"):
        assert main(["play", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("marl-aris play: error:") and err.count("\n") == 1
        assert f"{name}' is not a readable rerun recording" in err


def test_play_commands(tmp_path, monkeypatch):
    rrd = tiny_recording(tmp_path / "a.rrd")
    native = record_cli.viewer_command(rrd, web=False)
    assert Path(native[0]).name == "rerun"
    assert native[1:] == ["--bind", "127.0.0.1", "--port", "9876", "--", str(rrd.resolve())]
    web = record_cli.viewer_command(rrd, web=True, web_port=9191, grpc_port=9877)
    assert web[1:] == [
        "--serve-web",
        "--web-viewer-port",
        "9191",
        "--bind",
        "127.0.0.1",
        "--port",
        "9877",
        "--",
        str(rrd.resolve()),
    ]
    txt = tmp_path / "a.txt"
    txt.write_text("")
    with pytest.raises(UserError, match="not a .rrd"):
        record_cli.viewer_command(txt, web=False)
    with pytest.raises(UserError, match="--grpc-port"):
        record_cli.viewer_command(rrd, web=True, grpc_port=70000)

    ran = []

    class Viewer:  # a viewer that exits at once with status 3
        returncode = 3

        def __init__(self, cmd):
            ran.append(cmd)

        def wait(self, timeout=None):
            return 3

        def poll(self):
            return 3

    monkeypatch.setattr(subprocess, "Popen", Viewer)
    assert main(["play", str(rrd), "--web"]) == 3  # the viewer's exit status is passed on
    assert ran == [record_cli.viewer_command(rrd, web=True)]


def _free_ports(n: int) -> list[int]:
    """``n`` distinct free ports on 127.0.0.1 (held together while drawn, so two draws cannot
    return the same port)."""
    import contextlib
    import socket

    with contextlib.ExitStack() as stack:
        socks = [stack.enter_context(socket.socket()) for _ in range(n)]
        for sock in socks:
            sock.bind(("127.0.0.1", 0))
        return [sock.getsockname()[1] for sock in socks]


@pytest.mark.parametrize("name", ["-h.rrd", "--save=victim.rrd"])
def test_play_binds_localhost_and_reads_no_file_name_as_an_option(tmp_path, name):
    """The real viewers, started with hostile file names (no display here: native ``play``
    refuses with a hint to use ``--web``; the web viewer is stopped after it has started
    serving)."""
    import signal
    import time

    victim = tiny_recording(tmp_path / "victim.rrd")
    before = victim.read_bytes()
    (tmp_path / name).write_bytes(before)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(
        PYTHONPATH=str(ROOT), XDG_CONFIG_HOME=str(tmp_path / "xdg"), XDG_DATA_HOME=str(tmp_path / "xdg")
    )
    base = [sys.executable, "-m", "marl_aris", "play", f"./{name}"]
    proc = subprocess.Popen(
        [*base, "--grpc-port", str(_free_ports(1)[0])],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        native_out, _ = proc.communicate(timeout=60)
    finally:  # a viewer that did not fail (a display after all) is stopped with its session
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            native_out, _ = proc.communicate(timeout=60)
    grpc_port, web_port = _free_ports(2)
    proc = subprocess.Popen(
        [*base, "--web", "--grpc-port", str(grpc_port), "--web-port", str(web_port)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        import socket

        while proc.poll() is None and time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", web_port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # marl-aris and the rerun it started
        except ProcessLookupError:
            pass
        web_out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "Listening for gRPC connections on 127.0.0.1:" in web_out, web_out
    assert "0.0.0.0" not in web_out and "Usage:" not in web_out, web_out
    assert "no display" in native_out and "--web" in native_out and len(native_out.splitlines()) == 1
    assert victim.read_bytes() == before  # nothing was saved over it
