"""One writer per run folder: an exclusive lock held for the whole run.

``train`` (:func:`marl_aris.train.trainer.train`), every sweep job
(:func:`marl_aris.sweep.jobs.execute`), ``sweep`` on its sweep folder and ``reproduce`` on its
output folder hold the lock of the folder they write, from before the first file is touched to
after the last one is written. A second process that asks for the same folder gets a
:class:`RunFolderBusy` error (one line naming the folder and the holder's pid and host; exit
status 2 on the command line) and writes nothing, so a ``train --resume`` started beside a
running one, a scheduler's retry or a rerun sweep can no longer cut ``metrics.csv`` under the
first.

The lock is ``fcntl.flock(LOCK_EX | LOCK_NB)`` on :data:`LOCK_NAME` in the folder, opened with
``O_NOFOLLOW`` and required to be a regular file with one link (a symlink, FIFO or hard link
planted at its name is a one-line error, and nothing it points to is truncated). The kernel
drops it when the process ends, however it ends (``kill -9``, the OOM killer), so the file a dead
holder leaves never blocks anyone: it only records the last holder's pid and host. The holder
then removes the temporary files that killed writers left in the folder
(:func:`marl_aris.io.remove_dead_temporaries`).

Within one process the lock is re-entrant: a sweep job holds its run folder and the trainer it
calls asks for the same one. Across processes on a shared file system (Ray workers) it holds
where the file system supports ``flock`` (local disks; NFS emulates it with POSIX locks).
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import stat
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from marl_aris.errors import UserError
from marl_aris.io import remove_dead_temporaries
from marl_aris.run_dir import LOCK_NAME


class RunFolderBusy(UserError):
    """Another process holds the folder's lock."""


_held: dict[str, list] = {}
"""resolved folder -> [file descriptor of its lock file, nesting depth, whether the outermost
call created the folder], the locks of this process"""
_guard = threading.Lock()


@contextmanager
def hold_run_folder(folder: str | Path) -> Iterator[Path]:
    """Hold ``folder``'s lock for the ``with`` block (creating the folder if needed).

    A folder that the call created and that holds nothing but the lock file at the end (the
    run failed before writing anything) is removed again: nothing half-written stays behind.

    Yields:
        ``folder`` as a Path.

    Raises:
        RunFolderBusy: another process holds it (the message names the folder and its pid).
        UserError: the folder cannot be created or locked (named, with the reason).
    """
    folder = Path(folder)
    key = os.path.realpath(folder)
    with _guard:
        entry = _held.get(key)
        if entry is not None:
            entry[1] += 1
        else:
            created = not folder.exists()
            _held[key] = [_acquire(folder), 1, created]
    if entry is None:
        remove_dead_temporaries(folder, skip_marker=LOCK_NAME)
    try:
        yield folder
    finally:
        with _guard:
            entry = _held[key]
            entry[1] -= 1
            if entry[1] == 0:
                del _held[key]
                if entry[2]:  # this call created the folder
                    _remove_if_unused(folder)
                os.close(entry[0])  # closing the last descriptor releases the flock


def _remove_if_unused(folder: Path) -> None:
    """Remove the lock file and ``folder`` when the lock file is all it holds (the lock is still
    held: a process that opened the file meanwhile sees it replaced and tries again)."""
    try:
        if os.listdir(folder) == [LOCK_NAME]:
            os.unlink(folder / LOCK_NAME)
            os.rmdir(folder)
    except OSError:
        pass


ATTEMPTS = 10
"""times to open the lock file again when its holder removed it (or its folder) meanwhile"""


def _acquire(folder: Path) -> int:
    """Open and lock ``folder``'s lock file; returns its descriptor."""
    path = folder / LOCK_NAME
    for _ in range(ATTEMPTS):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            # never through a symlink planted at the lock file's name (its target would be
            # truncated), never blocking on a FIFO
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK, 0o666)
        except FileNotFoundError:  # the folder was removed between mkdir and open
            continue
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise UserError(
                    f"run folder {str(folder)!r} cannot be locked: {str(path)!r} is a "
                    "symbolic link, not a lock file; remove it"
                ) from None
            raise UserError(
                f"run folder {str(folder)!r} cannot be locked: cannot open "
                f"{str(path)!r} ({exc.strerror or exc})"
            ) from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            os.close(fd)  # a FIFO, device or hard link to another file: not ours to truncate
            kind = "a hard link to another file" if stat.S_ISREG(st.st_mode) else "not a regular file"
            raise UserError(
                f"run folder {str(folder)!r} cannot be locked: {str(path)!r} is {kind}, "
                "not a lock file; remove it"
            )
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _read_holder(fd)
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunFolderBusy(
                    f"run folder {str(folder)!r} is in use by another marl-aris process "
                    f"({holder}); wait for it to end or stop it, or choose another --out"
                ) from None
            raise UserError(f"run folder {str(folder)!r} cannot be locked ({exc.strerror or exc})") from None
        if _same_file(fd, path):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
            return fd
        os.close(fd)  # we locked a lock file its last holder had just removed: open it again
    raise UserError(
        f"run folder {str(folder)!r} cannot be locked: its lock file keeps "
        "disappearing (another process removes it)"
    )


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except OSError:
        return False


def _read_holder(fd: int) -> str:
    """``pid N on host H`` from the lock file (``pid unknown`` while the holder has not yet
    written it)."""
    try:
        pid, host = os.pread(fd, 256, 0).decode(errors="replace").split()[:2]
    except (OSError, ValueError):
        return "pid unknown"
    return f"pid {pid} on host {host}"
