"""Device and thread policy, the library's (the CLI, sweep jobs and the trainer read it here).

* :func:`torch_device` -- ``cpu``, ``cuda``, ``cuda:<n>`` or ``auto`` (cuda when a CUDA device is
  available, else cpu), as ``train.device`` and ``--device`` take them.
* :func:`resolve_device` -- that device for a run, plus the intra-op thread count: the
  ``MARL_ARIS_THREADS`` environment variable, else one thread on the CPU (the networks are small,
  and the simulator draws the next slot's noise on a second core).
* :func:`apply_thread_env` -- only the ``MARL_ARIS_THREADS`` part, what the envs do.

torch is imported inside the functions, so that importing this module (the CLI does, before any
argument or config check) stays light.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from marl_aris.errors import UserError

if TYPE_CHECKING:
    import torch

    from marl_aris.config import Config

THREADS_ENV = "MARL_ARIS_THREADS"
"""environment variable with the intra-op thread count (an integer >= 1)"""


def torch_device(device: torch.device | str) -> torch.device:
    """The torch device of ``device``: ``auto`` is cuda when a CUDA device is available, else
    cpu (as ``train.device``).

    Raises:
        UserError: cuda is asked for and no CUDA device is available, or the name is unknown.
    """
    import torch

    name = str(device)
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise UserError(f"device {name!r}: expected cpu, cuda, cuda:<n> or auto") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"device {name!r} (--device or train.device): no CUDA device is available (use cpu)")
    return dev


def resolve_device(requested: str | None, cfg: Config) -> torch.device:
    """``requested`` (``--device``) or ``cfg.train.device`` as :func:`torch_device` reads it, and
    the process's intra-op threads set (module docstring).

    Raises:
        UserError: as :func:`torch_device`, or ``MARL_ARIS_THREADS`` is not an integer >= 1.
    """
    import torch

    device = torch_device(requested or cfg.train.device)
    if not apply_thread_env() and device.type == "cpu":
        torch.set_num_threads(1)
    return device


def apply_thread_env() -> bool:
    """Set torch's intra-op threads from ``MARL_ARIS_THREADS`` if it is set; whether it was.

    The envs (:func:`marl_aris.parallel_env`, :func:`marl_aris.gym_env`,
    :func:`marl_aris.torchrl_env`, :class:`marl_aris.wrappers.FlatVectorEnv`) call this and set
    nothing else: a library does not change a process-wide setting behind its caller's back. An
    environment variable reaches the worker processes of RLlib, SB3's ``SubprocVecEnv`` or a
    sweep too, where the caller cannot call ``torch.set_num_threads`` itself.

    Raises:
        UserError: ``MARL_ARIS_THREADS`` is not an integer >= 1.
    """
    import torch

    threads = os.environ.get(THREADS_ENV)
    if threads is None:
        return False
    try:
        count = int(threads)
    except ValueError:
        count = 0
    if count < 1:
        raise UserError(f"{THREADS_ENV} must be an integer >= 1, got {threads!r}")
    torch.set_num_threads(count)
    return True
