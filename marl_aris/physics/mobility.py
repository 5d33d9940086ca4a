"""UAV moves and the safety constraints (paper Sec. III-A, constraints 10b-10c).

Every slot each UAV moves by ``step_m`` times one of the paper's five unit moves. A move that would
leave the area A, enter an obstacle's forbidden disk, or (M > 1) come closer than the separation
to another UAV is cancelled: the UAV stays and its safety flag xi_m is set.
"""

from __future__ import annotations

import functools

import torch

from marl_aris.contract import HOVER, NUM_MOVES

MOVES = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0), (0.0, 0.0))
"""unit moves by action index: left, right, down, up, hover (paper Sec. III-A; the indices are
the agent contract's, :data:`marl_aris.contract.NUM_MOVES` and :data:`~marl_aris.contract.HOVER`)"""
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


def apply_moves(
    pos: torch.Tensor,
    move: torch.Tensor,
    step_m: float,
    half_area_m: float,
    obstacles: torch.Tensor,
    forbidden_radius_m: float,
    separation_m: float,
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

    Returns:
        ``new_pos`` ``[N, M, 2]`` and ``violated`` ``[N, M]`` bool (xi_m).
    """
    proposed = pos + _step_table(pos.dtype, pos.device, float(step_m))[move]
    moving = move != HOVER
    ok = (proposed.abs() <= half_area_m).all(-1)
    if obstacles.shape[1]:
        ok &= (_sq_dist(proposed, obstacles) >= forbidden_radius_m**2).all(-1)
    M = pos.shape[1]
    if M > 1:
        other = ~torch.eye(M, dtype=torch.bool, device=pos.device)
        near_now = _sq_dist(proposed, pos) < separation_m**2
        near_next = _sq_dist(proposed, proposed) < separation_m**2
        ok &= ~((near_now | near_next) & other).any(-1)
    violated = moving & ~ok
    new_pos = torch.where(violated.unsqueeze(-1), pos, proposed)
    return new_pos, violated
