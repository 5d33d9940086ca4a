"""``marl-aris record`` (episodes of a policy to .rrd) and ``marl-aris play`` (open one in rerun).

``record CONFIG|RUN_DIR|CHECKPOINT --policy NAME --out FILE.rrd [--episodes N]`` writes one .rrd
per episode: FILE.rrd for one, FILE_ep000.rrd, FILE_ep001.rrd, ... for several
(:mod:`marl_aris.record.recorder`). ``play FILE.rrd`` opens the native viewer; ``play FILE.rrd
--web`` serves the web viewer; both bind their servers to localhost only (``--bind 127.0.0.1``)
and pass the file as an absolute path after ``--`` (:func:`viewer_command`).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import time
import warnings
from pathlib import Path

from marl_aris.cli.common import (
    Source,
    add_device_argument,
    add_set_argument,
    check_out_file,
    resolve_source,
    seed,
)
from marl_aris.cli.policies import POLICIES, make_policy
from marl_aris.device import resolve_device
from marl_aris.errors import UserError
from marl_aris.record.viewer import (
    GRPC_PORT,
    LOCALHOST,
    WEB_VIEWER_PORT,
    has_display,
    rerun_executable,
    stop,
)

RRD_SUFFIX = ".rrd"
"""suffix of rerun recordings (as :data:`marl_aris.record.recorder.RRD_SUFFIX`)"""
STOP_TIMEOUT_S = 3.0
"""after a signal, how long ``play`` waits for the viewer to exit on SIGTERM before SIGKILL"""


def register(sub) -> None:
    p = sub.add_parser("record", help="record episodes of a policy to rerun .rrd files", description=__doc__)
    p.add_argument("source", metavar="CONFIG|RUN_DIR|CHECKPOINT")
    p.add_argument("--policy", required=True, help="one of: " + ", ".join(POLICIES))
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.rrd",
        help="recording file; with --episodes N > 1, FILE_ep000.rrd ... FILE_ep<N-1>.rrd",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes to record (default 1)")
    p.add_argument("--seed", type=seed, default=0, help="evaluation seed (default 0)")
    add_set_argument(p)
    add_device_argument(p)
    p.set_defaults(func=run_record)

    q = sub.add_parser("play", help="open a .rrd recording in the rerun viewer", description=__doc__)
    q.add_argument("file", metavar="FILE.rrd")
    q.add_argument(
        "--web",
        action="store_true",
        help=f"serve the web viewer on http://{LOCALHOST}:PORT instead of the native one",
    )
    q.add_argument(
        "--web-port",
        type=int,
        default=WEB_VIEWER_PORT,
        help=f"web viewer HTTP port (default {WEB_VIEWER_PORT})",
    )
    q.add_argument(
        "--grpc-port",
        type=int,
        default=GRPC_PORT,
        help=f"port of the viewer's gRPC server, native or web (default {GRPC_PORT})",
    )
    q.set_defaults(func=run_play)


def run_name(source: Source, path: str) -> str:
    """The ``<run>`` part of recording names: the run folder's name, a checkpoint's folder's
    name, or the config file's stem."""
    if source.run_dir is not None:
        return source.run_dir.resolve().name
    if source.checkpoint is not None:
        return source.checkpoint.resolve().parent.name
    return Path(path).stem


def run_record(args: argparse.Namespace) -> int:
    # rerun and torch load here, not when the CLI starts
    from marl_aris.evaluation import summarize
    from marl_aris.record.recorder import episode_paths, record_episodes

    for path in episode_paths(args.out, args.episodes):  # bad --out / --episodes fail before any work
        check_out_file(path)
    source = resolve_source(args.source, args.overrides)
    device = resolve_device(args.device, source.config)
    policy = make_policy(args.policy, source)
    written, stats = record_episodes(
        source.config,
        policy,
        args.out,
        args.episodes,
        args.seed,
        device,
        run_name(source, args.source),
        args.policy,
    )
    summary = summarize(stats, args.policy, args.seed)
    print(
        f"policy {args.policy}: {len(written)} episode(s), mean reward "
        f"{summary['mean_reward']:.2f}, mean sum rate {summary['mean_sum_rate']:.3f} bps/Hz"
    )
    for path in written:
        print(f"  wrote {path}")
    print(f"play with: marl-aris play {written[0]}")
    return 0


def viewer_command(
    file: str | Path, web: bool, web_port: int = WEB_VIEWER_PORT, grpc_port: int = GRPC_PORT
) -> list[str]:
    """The ``rerun`` command line that plays ``file``.

    Both viewers bind their servers to :data:`LOCALHOST` only (``--bind``; rerun's default is
    every interface), and the file comes last, resolved to an absolute path after ``--``, so no
    file name (``-h.rrd``, ``--save=x.rrd``) can be read as an option.

    Raises:
        UserError: the file is a folder, is missing, is not a ``.rrd`` file, or a port is out
            of range.
    """
    path = Path(file)
    if path.is_dir():
        raise UserError(f"{str(file)!r} is a folder: play opens one {RRD_SUFFIX} recording file")
    if not path.is_file():
        raise UserError(f"{str(file)!r} does not exist (expected a {RRD_SUFFIX} recording)")
    if path.suffix != RRD_SUFFIX:
        raise UserError(f"{str(file)!r} is not a {RRD_SUFFIX} recording")
    _check_readable(path)
    ports = (("--grpc-port", grpc_port), ("--web-port", web_port))
    for flag, port in ports if web else ports[:1]:
        if not 1 <= port <= 65535:
            raise UserError(f"{flag} must be in 1..65535, got {port}")
    server = ["--bind", LOCALHOST, "--port", str(grpc_port)]
    web_args = ["--serve-web", "--web-viewer-port", str(web_port)] if web else []
    return [rerun_executable(), *web_args, *server, "--", str(path.resolve())]


def _check_readable(path: Path) -> None:
    """Read every chunk of the recording once (milliseconds for an episode), so that a corrupt
    or truncated file is a one-line error here rather than an empty or failing viewer."""
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" on a truncated file: the error follows
            for _ in RrdReader(path).stream():
                pass
    except (RuntimeError, OSError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{str(path)!r} is not a readable rerun recording ({reason[:160]})") from None


def run_play(args: argparse.Namespace) -> int:
    """Run the viewer until it exits; SIGTERM, SIGINT or SIGHUP to ``play`` stop it too (exit
    status 128 + the signal's number), so no viewer or server is left listening."""
    cmd = viewer_command(args.file, args.web, args.web_port, args.grpc_port)  # checks the file first
    if not args.web and not has_display():
        raise UserError(
            "no display for the native viewer (DISPLAY / WAYLAND_DISPLAY unset): use "
            f"`marl-aris play {args.file} --web` and open http://{LOCALHOST}:"
            f"{args.web_port} (through `ssh -L` on a remote machine)"
        )
    if args.web:
        print(f"serving the web viewer on http://{LOCALHOST}:{args.web_port} (Ctrl-C to stop)")
    caught: list[tuple[int, float]] = []  # (signal, when)
    signals = [signal.SIGTERM, signal.SIGINT] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {
        s: signal.signal(s, lambda signum, frame: caught.append((signum, time.monotonic()))) for s in signals
    }  # before the viewer starts, so no signal finds it unattended
    proc = None
    try:
        proc = subprocess.Popen(cmd)
        while True:  # the handler only notes the signal: waiting on proc inside it would deadlock
            try:
                code = proc.wait(timeout=0.1)
                break
            except subprocess.TimeoutExpired:
                if caught and proc.poll() is None:
                    proc.terminate()
                    if time.monotonic() - caught[0][1] > STOP_TIMEOUT_S:
                        proc.kill()
    finally:
        stop(proc)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 128 + caught[0][0] if caught else code
