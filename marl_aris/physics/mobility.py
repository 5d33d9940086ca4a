"""UAV moves and the safety constraints (paper Sec. III-A, constraints 10b-10c); user mobility.

Every slot each UAV moves by ``step_m`` times one of the paper's five unit moves. A move that would
leave the area A, enter an obstacle's forbidden disk, come within d_min of the footprint of a
building at or above the UAV altitude (``no_fly``, :mod:`marl_aris.scenario.city`), or (M > 1)
come closer than the separation to another UAV is cancelled: the UAV stays and its safety flag
xi_m is set.
"""

from __future__ import annotations

import functools

import torch

from marl_aris.physics.blockage import footprint_clearance2

NUM_MOVES = 5
"""choices of one UAV's move: 0 left, 1 right, 2 down, 3 up, 4 hover (paper Sec. III-A;
:data:`MOVES` holds their displacements)"""
HOVER = 4
"""move index of hover"""

MOVES = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0), (0.0, 0.0))
"""unit moves by action index: left, right, down, up, hover (paper Sec. III-A; the indices of
:data:`NUM_MOVES` and :data:`HOVER`)"""
MOVE_NAMES = ("left", "right", "down", "up", "hover")
assert len(MOVES) == NUM_MOVES and MOVE_NAMES[HOVER] == "hover"


@functools.cache
def move_table(dtype: torch.dtype, device: torch.device | str) -> torch.Tensor:
    """``[5, 2]`` float, the unit moves of :data:`MOVES` (cached per dtype and device: read-only)."""
    return torch.tensor(MOVES, dtype=dtype, device=device)


@functools.cache
def _step_table(dtype: torch.dtype, device: torch.device, step_m: float) -> torch.Tensor:
    """``[5, 2]`` the moves of :data:`MOVES` times ``step_m`` (cached: read-only)."""
    with torch.inference_mode(False), torch.no_grad():
        return step_m * move_table(dtype, device)


def _sq_dist(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``[N, A, B]`` squared distances between ``[N, A, 2]`` and ``[N, B, 2]`` points (exact)."""
    return (a.unsqueeze(2) - b.unsqueeze(1)).square().sum(-1)


def _clear(
    xy: torch.Tensor,
    half_area_m: float,
    obstacles: torch.Tensor,
    forbidden_radius_m: float,
    no_fly: torch.Tensor | None = None,
) -> torch.Tensor:
    """``[N, P]`` bool: points ``xy [N, P, 2]`` lie in A and outside every forbidden disk
    (constraints 10b-10c; obstacles ``[N, O, 2]``), and at least d_min from every ``no_fly``
    footprint (``[N, B, 6]`` boxes, :func:`~marl_aris.physics.blockage.footprint_clearance2`)."""
    ok = (xy.abs() <= half_area_m).all(-1)
    if obstacles.shape[1]:
        ok &= (_sq_dist(xy, obstacles) >= forbidden_radius_m**2).all(-1)
    if no_fly is not None and no_fly.shape[1]:
        ok &= (footprint_clearance2(xy, no_fly) >= forbidden_radius_m**2).all(-1)
    return ok


def apply_moves(
    pos: torch.Tensor,
    move: torch.Tensor,
    step_m: float,
    half_area_m: float,
    obstacles: torch.Tensor,
    forbidden_radius_m: float,
    separation_m: float,
    no_fly: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Move every UAV, cancelling illegal moves.

    A UAV's move is legal when its new position lies in A (|x|, |y| <= L/2), at least d_min from
    every obstacle centre (horizontal distance; the forbidden zone is a disk), and, for M > 1, at
    least ``separation_m`` from every other UAV's current and proposed positions (one pass, so the
    rule does not depend on the order of the UAVs). Hovering is always legal and never flagged.

    Args:
        pos: ``[N, M, 2]`` float, current positions in metres.
        move: ``[N, M]`` long, action indices into :data:`MOVES`.
        step_m: distance of one move in metres.
        half_area_m: L/2.
        obstacles: ``[N, O, 2]`` float, obstacle centres.
        forbidden_radius_m: d_min.
        separation_m: minimum UAV-UAV distance.
        no_fly: ``[N, B, 6]`` float boxes of the buildings at or above the UAV altitude (a
            position closer than d_min to a footprint is illegal); None: no buildings.

    Returns:
        ``new_pos`` ``[N, M, 2]`` and ``violated`` ``[N, M]`` bool (xi_m).
    """
    proposed = pos + _step_table(pos.dtype, pos.device, float(step_m))[move]
    moving = move != HOVER
    ok = _clear(proposed, half_area_m, obstacles, forbidden_radius_m, no_fly)
    M = pos.shape[1]
    if M > 1:
        other = ~torch.eye(M, dtype=torch.bool, device=pos.device)
        near_now = _sq_dist(proposed, pos) < separation_m**2
        near_next = _sq_dist(proposed, proposed) < separation_m**2
        ok &= ~((near_now | near_next) & other).any(-1)
    violated = moving & ~ok
    new_pos = torch.where(violated.unsqueeze(-1), pos, proposed)
    return new_pos, violated


def legal_moves(
    pos: torch.Tensor,
    step_m: float,
    half_area_m: float,
    obstacles: torch.Tensor,
    forbidden_radius_m: float,
    separation_m: float,
    no_fly: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which of the five moves of every UAV :func:`apply_moves` would not cancel, judged against
    the other UAVs' current positions (their proposed ones are not known yet); hover always.

    Args:
        pos: ``[N, M, 2]`` float, current positions in metres.
        step_m, half_area_m, obstacles, forbidden_radius_m, separation_m, no_fly: as
            :func:`apply_moves`.

    Returns:
        ``ok`` ``[N, M, 5]`` bool, and the candidate positions ``[N, M, 5, 2]``.
    """
    N, M, _ = pos.shape
    cand = pos.unsqueeze(2) + _step_table(pos.dtype, pos.device, float(step_m))  # [N, M, 5, 2]
    ok = _clear(
        cand.reshape(N, M * NUM_MOVES, 2), half_area_m, obstacles, forbidden_radius_m, no_fly
    ).reshape(N, M, NUM_MOVES)
    if M > 1:
        other = ~torch.eye(M, dtype=torch.bool, device=pos.device)  # [M, M']
        d2 = (cand.unsqueeze(3) - pos.unsqueeze(1).unsqueeze(1)).square().sum(-1)  # [N, M, 5, M']
        ok &= ~((d2 < separation_m**2) & other.unsqueeze(1)).any(-1)
    ok[..., HOVER] = True  # hovering is always legal
    return ok, cand


def moves_toward(
    pos: torch.Tensor,
    target: torch.Tensor,
    step_m: float,
    half_area_m: float,
    obstacles: torch.Tensor,
    forbidden_radius_m: float,
    separation_m: float,
    no_fly: torch.Tensor | None = None,
) -> torch.Tensor:
    """The greedy unit move of every UAV toward its target: of the five moves, the one whose
    position is nearest ``target`` (horizontal distance) among the :func:`legal_moves`; hover
    when no move comes nearer. Positions only, no CSI. An obstacle straight ahead stops the UAV
    at its forbidden disk (a local minimum: the rule does not plan around it).

    Args:
        pos: ``[N, M, 2]`` float, current positions in metres.
        target: ``[N, M, 2]`` float, each UAV's target in metres.
        step_m, half_area_m, obstacles, forbidden_radius_m, separation_m, no_fly: as
            :func:`apply_moves`.

    Returns:
        ``[N, M]`` long, indices into :data:`MOVES`.
    """
    ok, cand = legal_moves(pos, step_m, half_area_m, obstacles, forbidden_radius_m, separation_m, no_fly)
    dist = (cand - target.unsqueeze(2)).square().sum(-1).masked_fill(~ok, torch.inf)
    # hover unless a move comes strictly nearer (no dithering around the target)
    best = dist.argmin(-1)
    return torch.where(
        dist.gather(-1, best.unsqueeze(-1)).squeeze(-1) < dist[..., HOVER], best, torch.full_like(best, HOVER)
    )


def assign_targets(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """Greedy one-to-one assignment of sources to targets by distance: repeatedly the nearest
    remaining (source, target) pair of each environment, min(M, F) rounds.

    Args:
        src: ``[N, M, 2]`` float, e.g. the UAV starts; dst: ``[N, F, 2]`` float, e.g. the edge
            users.

    Returns:
        ``[N, M]`` long, the target index of each source; -1 for the M - F sources left without
        one when M > F.
    """
    N, M, _ = src.shape
    F = dst.shape[1]
    d2 = _sq_dist(src, dst)  # [N, M, F]
    out = torch.full((N, M), -1, dtype=torch.long, device=src.device)
    rows = torch.arange(N, device=src.device)
    for _ in range(min(M, F)):  # rounds of the matching, each batched over the environments
        flat = d2.reshape(N, M * F).argmin(-1)
        m, f = flat // F, flat % F
        out[rows, m] = f
        d2[rows, m, :] = torch.inf
        d2[rows, :, f] = torch.inf
    return out


def random_headings(z: torch.Tensor) -> torch.Tensor:
    """Unit vectors of uniform heading from complex standard normals: ``z / |z|`` as ``(x, y)``
    (the phase of a CN(0, 1) draw is uniform on [-pi, pi)).

    Args:
        z: ``[...]`` complex. Returns: ``[..., 2]`` float.
    """
    xy = torch.view_as_real(z)
    return xy / xy.square().sum(-1, keepdim=True).sqrt().clamp_min(torch.finfo(xy.dtype).tiny)


def in_user_region(
    xy: torch.Tensor, bs_xy: torch.Tensor, home_xy: torch.Tensor, radius_m: float, half_area_m: float
) -> torch.Tensor:
    """``[N, U]`` bool: each user lies in its region.

    Centre user i (the first I users): inside its own cell's disk (``|p - BS_i| <= r``). Edge
    user f (the rest): outside every cell's disk (``> r`` from every BS, as the layout builder
    draws them) and within r of its start ``home_xy`` (so it stays at its cluster's boundary).
    Every user: inside the area A.

    Args:
        xy: ``[N, U, 2]`` positions, metres; bs_xy: ``[N, I, 2]``; home_xy: ``[N, U, 2]``
            (the episode's start positions); radius_m: r; half_area_m: L/2.
    """
    I = bs_xy.shape[1]
    r2 = radius_m**2
    ok = (xy.abs() <= half_area_m).all(-1)
    own = (xy[:, :I] - bs_xy).square().sum(-1) <= r2  # [N, I]
    edge = xy[:, I:]
    outside = (_sq_dist(edge, bs_xy) > r2).all(-1)  # [N, F]
    near_home = (edge - home_xy[:, I:]).square().sum(-1) <= r2
    return ok & torch.cat([own, outside & near_home], -1)


def move_users(
    xy: torch.Tensor,
    heading: torch.Tensor,
    step_m: float,
    bs_xy: torch.Tensor,
    home_xy: torch.Tensor,
    radius_m: float,
    half_area_m: float,
    buildings: torch.Tensor | None = None,
) -> torch.Tensor:
    """One slot of the ``random_walk`` user mobility (``scenario.user_mobility``).

    Every user steps ``step_m = user_speed_mps * slot_duration_s`` metres along its heading; a
    step that would leave the user's region (:func:`in_user_region`) or enter a building's
    footprint is cancelled and the user waits that slot, so centre users stay in their cell,
    edge users outside every cell, and every user in the streets.

    Args:
        xy: ``[N, U, 2]`` float, user positions in metres (centre users c0.., then edge users).
        heading: ``[N, U, 2]`` float, unit vectors (:func:`random_headings`).
        step_m: metres per slot.
        bs_xy: ``[N, I, 2]`` BS positions; home_xy: ``[N, U, 2]`` the users' start positions.
        radius_m: r, cell radius; half_area_m: L/2.
        buildings: ``[N, B, 6]`` float boxes (:func:`~marl_aris.physics.blockage.boxes_from_buildings`);
            None: no buildings.

    Returns:
        ``[N, U, 2]`` the new positions.
    """
    proposed = xy + step_m * heading
    ok = in_user_region(proposed, bs_xy, home_xy, radius_m, half_area_m)
    if buildings is not None and buildings.shape[1]:
        ok &= (footprint_clearance2(proposed, buildings) > 0).all(-1)
    return torch.where(ok.unsqueeze(-1), proposed, xy)
