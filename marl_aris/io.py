"""Atomic file writes (a reader never sees a half-written result, checkpoint or config), the
removal of what a killed writer left behind, and the short digests that keep file and recording
names distinct."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

TMP_SUFFIX = ".tmp"
"""suffix of :func:`atomic_write`'s temporary files, ``.<name>.<pid>.<random>.tmp``"""


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, fsync it, then rename it over.

    The temporary file is ``.<name>.<pid>.<random>.tmp`` in the target's folder: a process
    killed part-way (``kill -9``) leaves it, and :func:`remove_dead_temporaries` (called by the
    holder of a run folder's lock, :mod:`marl_aris.runlock`) removes it once its writer is dead.

    Raises:
        OSError: with ``filename`` set to ``path`` where the error named no file (a full disk
            fails in ``write``, whose message would not say where).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=TMP_SUFFIX, dir=path.parent)
    except OSError as exc:
        raise _naming(exc, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        with open(tmp_path, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give a normal file's mode
        os.replace(tmp_path, path)
    except OSError as exc:
        raise _naming(exc, path) from None
    finally:
        tmp_path.unlink(missing_ok=True)


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` itself when it names a file that is not a temporary one, else the same error
    naming ``path``."""
    name = exc.filename
    if name is not None and not Path(str(name)).name.endswith(TMP_SUFFIX):
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write(path, lambda tmp: tmp.write_text(text))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    atomic_write(path, lambda tmp: tmp.write_bytes(data))


def writer_pid(name: str) -> int | None:
    """The pid in the name of a temporary file of :func:`atomic_write`, None when the name is
    not one (or is of an older release, which did not put the pid in it)."""
    if not (name.startswith(".") and name.endswith(TMP_SUFFIX)):
        return None
    parts = name[1 : -len(TMP_SUFFIX)].split(".")
    if len(parts) < 3 or not parts[-2].isdigit():  # <name>.<pid>.<random>; <name> may hold dots
        return None
    return int(parts[-2])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_dead_temporaries(folder: str | Path, skip_marker: str | None = None) -> list[Path]:
    """Remove the temporary files that killed writers of :func:`atomic_write` left in ``folder``
    and its sub-folders; returns what was removed.

    Only the holder of ``folder``'s lock may call it (:func:`marl_aris.runlock.hold_run_folder`):
    it knows that no other process writes there. Even so a file is removed only when the pid in
    its name is not a live process (or the name has no pid: an older release's). A sub-folder
    holding a file named ``skip_marker`` (its own lock) has its own holder and is left alone.
    """
    removed = []
    for root, dirs, files in os.walk(folder):
        if skip_marker is not None:
            dirs[:] = [d for d in dirs if not os.path.exists(os.path.join(root, d, skip_marker))]
        for name in files:
            if not (name.startswith(".") and name.endswith(TMP_SUFFIX)):
                continue
            pid = writer_pid(name)
            if pid is not None and _alive(pid):
                continue
            path = Path(root, name)
            try:
                path.unlink()
            except OSError:  # gone meanwhile, or a read-only folder: nothing to clean there
                continue
            removed.append(path)
    return removed


def short_digest(text: str) -> str:
    """Eight hex digits of the SHA-1 of ``text``: a name part that tells apart what ``text``
    describes (sweep job names, recording ids)."""
    return hashlib.sha1(text.encode()).hexdigest()[:8]
