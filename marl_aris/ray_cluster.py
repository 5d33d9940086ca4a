"""Joining Ray: the one way the sweep's ``ray`` backend and the trainer's rollout workers connect.

Without an address a local Ray instance is started (no dashboard) and shut down by whoever
started it; with one (``auto``, ``host:6379``, ``ray://host:10001``) the process joins that
cluster, whose nodes need ``marl_aris`` installed. An address that accepts no connection fails
within :data:`PROBE_TIMEOUT_S` with one line (Ray itself retries for minutes). A process already
connected to Ray (``ray.init`` called by its caller) keeps that connection.

``pip install 'marl-aris[ray]'``; Ray is imported only here, inside the functions.
"""

from __future__ import annotations

import os
import socket

from marl_aris.errors import UserError

PROBE_TIMEOUT_S = 5.0
"""seconds to wait for a cluster address to accept a connection (Ray itself retries for minutes)"""


def ray_module(what: str, otherwise: str = ""):
    """The ``ray`` module; when it is not installed a :class:`UserError` saying that ``what``
    needs it (and ``otherwise``, what to do instead, in parentheses)."""
    try:
        import ray
    except ImportError:
        alternative = f" ({otherwise})" if otherwise else ""
        raise UserError(f"{what} needs Ray: pip install 'marl-aris[ray]'{alternative}") from None
    return ray


def probe(address: str, flag: str) -> None:
    """Fail fast (one line naming ``flag``) when ``host:port`` (or ``ray://host:port``) accepts no
    connection; ``auto`` and bare names are left to Ray, which fails quickly on them itself."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S).close()
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise UserError(f"{flag} {address}: no Ray cluster answers there ({reason})") from None


def connect(address: str | None, flag: str, what: str, otherwise: str = "") -> bool:
    """Connect this process to Ray (module docstring); whether this call connected it (then the
    caller calls ``ray.shutdown()`` when it is done), False when it already was.

    Args:
        address: a running cluster's address, or None for a local instance.
        flag: the command-line option the address came from, for the messages.
        what, otherwise: what needs Ray and what to do instead, for the message when it is not
            installed (:func:`ray_module`).
    """
    ray = ray_module(what, otherwise)
    if ray.is_initialized():
        return False
    kwargs: dict = {"address": address}
    if address is None:
        kwargs["include_dashboard"] = False
    else:
        probe(address, flag)
    try:
        ray.init(**kwargs)
    except ConnectionError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{flag} {address}: cannot reach a Ray cluster ({first})") from None
    return True


def is_local(started: bool, address: str | None) -> bool:
    """Whether the Ray instance was started by this process on this machine (``started`` by
    :func:`connect` without an address, and no ``RAY_ADDRESS`` pointing elsewhere)."""
    return started and address is None and "RAY_ADDRESS" not in os.environ
