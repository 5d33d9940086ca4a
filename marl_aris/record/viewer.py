"""Starting rerun viewers safely: on localhost only, and never where no window can open.

Used by the live view of ``render_mode="human"`` (:mod:`marl_aris.record.live`) and by
``marl-aris play`` (:mod:`marl_aris.cli.record`). rerun's own ``spawn`` starts the viewer with
its gRPC server on every interface (``--bind`` defaults to 0.0.0.0 and ``rr.spawn`` has no way
to change it), so :func:`spawn_viewer` starts the same command itself with ``--bind 127.0.0.1``.
Nothing here imports rerun.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from marl_aris.errors import UserError

LOCALHOST = "127.0.0.1"
"""the only address a viewer started here binds (native and web viewer)"""
GRPC_PORT = 9876
"""default port of the viewer's gRPC server (rerun's default)"""
WEB_VIEWER_PORT = 9090
"""default HTTP port of the web viewer (rerun's default)"""
SPAWN_TIMEOUT_S = 10.0
"""how long :func:`spawn_viewer` waits for a new viewer to listen before giving up"""
VIEWER_MEMORY_LIMIT = "75%"
"""``--memory-limit`` of a spawned viewer (rerun's ``spawn`` default)"""
SERVER_MEMORY_LIMIT = "1GiB"
"""``--server-memory-limit`` of a spawned viewer (rerun's ``spawn`` default)"""


def has_display() -> bool:
    """Whether a native viewer can open a window: always on macOS and Windows; elsewhere (Linux,
    BSD) only with ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY`` set."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (beside the Python interpreter, else on PATH).

    Raises:
        UserError: none found.
    """
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    found = shutil.which("rerun")
    if found is None:
        raise UserError(
            "the rerun viewer was not found: install rerun-sdk (pip install 'rerun-sdk>=0.41,<0.42')"
        )
    return found


def listening(port: int, host: str = LOCALHOST, timeout_s: float = 0.2) -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def grpc_url(port: int = GRPC_PORT) -> str:
    """The SDK's URL of the viewer listening on localhost ``port``."""
    return f"rerun+http://{LOCALHOST}:{port}/proxy"


def spawn_viewer(port: int = GRPC_PORT, timeout_s: float = SPAWN_TIMEOUT_S) -> subprocess.Popen:
    """Start a native viewer whose gRPC server binds ``127.0.0.1:port`` and wait until it
    listens. It is detached (its own session), so it outlives the Python process, as rerun's
    ``spawn`` leaves it.

    Raises:
        UserError: no display (:func:`has_display`) or no ``rerun`` executable.
        RuntimeError: the viewer exited or did not listen within ``timeout_s``; the message's
            first line says why (its first line of stderr).
    """
    if not has_display():
        raise UserError("no display for the native rerun viewer (DISPLAY / WAYLAND_DISPLAY unset)")
    cmd = [
        rerun_executable(),
        "--bind",
        LOCALHOST,
        "--port",
        str(port),
        "--memory-limit",
        VIEWER_MEMORY_LIMIT,
        "--server-memory-limit",
        SERVER_MEMORY_LIMIT,
        "--expect-data-soon",
    ]
    err = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=err,
        start_new_session=True,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    deadline = time.monotonic() + timeout_s
    while not listening(port):
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            err.seek(0)
            lines = [ln for ln in err.read().decode(errors="replace").splitlines() if ln.strip()]
            why = lines[-1].strip()[:200] if lines else f"exit status {proc.returncode}"
            raise RuntimeError(f"the rerun viewer did not start ({why})")
        time.sleep(0.05)
    return proc


def stop(proc: subprocess.Popen | None, timeout_s: float = 3.0) -> None:
    """Terminate ``proc`` (SIGTERM, then SIGKILL after ``timeout_s``) if it still runs; never
    raises."""
    if proc is None or proc.poll() is not None:
        return
    try:
        proc.terminate()
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    except OSError:
        pass
