"""Exhaustive search, the paper's "optimal" reference (SPEC.md section 5).

1. **Reward map.** On a grid over A (spacing ``baseline.grid_m``, anchored at the UAV start), the
   expected per-slot reward of an ARIS hovering in each cell, estimated by Monte Carlo over
   ``baseline.mc_samples`` fading draws, each with CSI-aware co-phasing and the best lambda on the
   fine grid (what the ``closed_form`` policy does at its position; the map uses the
   coarse-to-fine lambda search for speed, the policy the exact one). Every cell uses the
   same draws (common random numbers), so the path follows geometry rather than sampling noise.
   When ``grid_m`` is coarser than ``scenario.step_m`` the map is interpolated bilinearly onto the
   move grid.
2. **Trajectory.** Dynamic programming over the move grid for the T-slot path of unit moves from
   the start that maximises the summed expected reward, moving only through legal cells (inside
   A, outside every forbidden disk): ``V_t(x) = max_{y in N(x)} r(y) + V_{t+1}(y)``, where N(x) is x
   and its four neighbours (the reward of slot t is earned at the position after its move).
3. **Policy.** Follows the path; every slot co-phases with CSI and searches the best lambda.

The plan depends only on the layout and the radio/system settings, so it is cached on disk
(``$MARL_ARIS_CACHE``, default ``~/.cache/marl_aris``) keyed by a hash of those settings.
Only one UAV is supported (a joint search over M paths grows as 5^(M T)).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from marl_aris.config import Config, config_to_dict, load_config
from marl_aris.errors import UserError
from marl_aris.io import atomic_write_bytes
from marl_aris.physics.mobility import MOVES
from marl_aris.policies import Action, Policy
from marl_aris.sim.simulator import BatchedSimulator

ROWS_PER_CHUNK = 4096
"""simulator rows (cells x fading draws) evaluated at once"""
CACHE_VERSION = 2
"""bump when the plan computation changes, to invalidate old cache files"""


@dataclass
class ExhaustivePlan:
    """The exhaustive-search result for one layout.

    Attributes:
        xs, ys: ``[Gx]``, ``[Gy]`` move-grid coordinates in metres.
        reward_map: ``[Gy, Gx]`` expected per-slot reward of hovering in each cell (-inf where
            illegal).
        moves: ``[T]`` long, the move index of each slot (0 left, 1 right, 2 down, 3 up, 4 hover).
        path: ``[T, 2]`` metres, the position after each slot's move.
        expected_return: sum of the reward map along the path (expected episode reward).
    """

    xs: torch.Tensor
    ys: torch.Tensor
    reward_map: torch.Tensor
    moves: torch.Tensor
    path: torch.Tensor
    expected_return: float


def _axis(start: float, half: float, step: float) -> torch.Tensor:
    """Grid coordinates ``start + k step`` that lie in [-half, half]."""
    lo = -int(np.floor((start + half) / step + 1e-9))
    hi = int(np.floor((half - start) / step + 1e-9))
    return start + step * torch.arange(lo, hi + 1, dtype=torch.float64)


def reward_map(cfg: Config, xs: torch.Tensor, ys: torch.Tensor, seed: int,
               device: torch.device | str = "cpu") -> torch.Tensor:
    """Monte Carlo expected per-slot reward ``[Gy, Gx]`` of hovering at every grid cell."""
    mc = cfg.baseline.mc_samples
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    cells = torch.stack([gx.flatten(), gy.flatten()], -1)  # [C, 2]
    per_chunk = max(ROWS_PER_CHUNK // mc, 1)
    sim = BatchedSimulator(cfg, per_chunk * mc, device, seed=seed, prefetch=False)
    # common random numbers: every cell sees the same mc fading draws, so the map's
    # differences between cells come from geometry, not from sampling noise
    gen = torch.Generator(device=sim.device).manual_seed(seed)
    draws = torch.randn(mc, sim.noise.width, dtype=sim.cdtype, device=sim.device, generator=gen)
    use_search = cfg.system.access == "noma"

    def fast_search(gain, gain_int):  # coarse-to-fine: ~99.9% of the grid optimum, ~40x cheaper
        return sim.lambda_search(gain, gain_int, exact=False)

    total = torch.empty(len(cells), dtype=torch.float64)
    for start in range(0, len(cells), per_chunk):
        chunk = cells[start:start + per_chunk]
        n = len(chunk)
        uav = chunk.repeat_interleave(mc, 0).to(sim.dtype).to(sim.device)
        if n < per_chunk:  # pad the last chunk to the simulator's batch size
            uav = torch.cat([uav, uav[:1].expand(sim.num_envs - len(uav), -1)])
        channels = sim.draw_channels(uav.unsqueeze(1), draws.repeat(per_chunk, 1))
        out = sim.finish(channels, sim.cophase, fast_search if use_search else None)
        total[start:start + n] = out.reward[: n * mc].view(n, mc).double().mean(1).cpu()
    sim.close()
    return total.view(len(ys), len(xs))


def bilinear(coarse: torch.Tensor, cx: torch.Tensor, cy: torch.Tensor, xs: torch.Tensor,
             ys: torch.Tensor) -> torch.Tensor:
    """``coarse [Gy', Gx']`` given on the axes (cx, cy), sampled bilinearly at the coordinates
    (xs, ys) -> ``[Gy, Gx]``; beyond the coarse grid's extent the edge value is held."""

    def normalised(at: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:  # axis ends -> -1, +1
        span = axis[-1] - axis[0]
        return (at - axis[0]) / span * 2.0 - 1.0 if span > 0 else torch.zeros_like(at)

    gx, gy = torch.meshgrid(normalised(xs, cx), normalised(ys, cy), indexing="xy")
    where = torch.stack([gx, gy], -1).to(coarse.dtype)[None]  # [1, Gy, Gx, 2], (x, y) order
    return torch.nn.functional.grid_sample(coarse[None, None], where, mode="bilinear",
                                           padding_mode="border", align_corners=True)[0, 0]


def legal_mask(cfg: Config, layout, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
    """``[Gy, Gx]`` bool: inside A and outside every forbidden disk."""
    gx, gy = torch.meshgrid(xs, ys, indexing="xy")
    half = layout.area_m / 2.0
    ok = (gx.abs() <= half + 1e-9) & (gy.abs() <= half + 1e-9)
    for ox, oy in layout.obstacles_xy:
        ok &= (gx - ox) ** 2 + (gy - oy) ** 2 >= cfg.scenario.forbidden_radius_m ** 2
    return ok


def best_path(r: torch.Tensor, start_ij: tuple[int, int], T: int) -> tuple[torch.Tensor, float]:
    """Dynamic programming for the best T-slot path of unit moves on the grid.

    Args:
        r: ``[Gy, Gx]`` per-slot reward of each cell, -inf where illegal.
        start_ij: (row, column) of the start cell.
        T: slots.

    Returns:
        ``moves [T]`` long (indices into :data:`~marl_aris.physics.mobility.MOVES`) and the
        summed reward along the path.
    """
    Gy, Gx = r.shape
    offsets = [(int(dy), int(dx)) for dx, dy in MOVES]  # (row, col) offset of each move
    V = torch.zeros(Gy, Gx, dtype=torch.float64)
    choice = torch.empty(T, Gy, Gx, dtype=torch.long)
    neg = torch.full((Gy + 2, Gx + 2), float("-inf"), dtype=torch.float64)
    for t in range(T - 1, -1, -1):
        padded = neg.clone()
        padded[1:-1, 1:-1] = r + V
        cand = torch.stack([padded[1 + dy: 1 + dy + Gy, 1 + dx: 1 + dx + Gx] for dy, dx in offsets])
        V, choice[t] = cand.max(0)
    moves = torch.empty(T, dtype=torch.long)
    i, j = start_ij
    for t in range(T):
        m = int(choice[t, i, j])
        moves[t] = m
        i, j = i + offsets[m][0], j + offsets[m][1]
    return moves, float(V[start_ij])


def _cache_path(cfg: Config, seed: int) -> Path:
    d = config_to_dict(cfg)
    relevant = {k: d[k] for k in ("scenario", "channel", "system")}
    relevant["baseline"] = {k: d["baseline"][k] for k in ("lam_grid_step", "grid_m", "mc_samples")}
    relevant["seed"], relevant["version"] = seed, CACHE_VERSION
    key = hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:20]
    root = Path(os.environ.get("MARL_ARIS_CACHE", Path.home() / ".cache" / "marl_aris"))
    return root / "exhaustive" / f"{key}.pt"


def plan(cfg: Config, seed: int = 0, device: torch.device | str = "cpu",
         cache: bool = True) -> ExhaustivePlan:
    """Compute (or load from the cache) the exhaustive-search plan for ``cfg``'s layout."""
    if cfg.scenario.num_uavs != 1:
        raise UserError("exhaustive search supports scenario.num_uavs = 1 "
                        f"(got {cfg.scenario.num_uavs})")
    if cfg.scenario.resample_layout:
        raise UserError("exhaustive search needs a fixed layout (scenario.resample_layout: false)")
    cfg = load_config(cfg, {"agents.phase_mode": "learned", "agents.trajectory": "learned"})
    path = _cache_path(cfg, seed)
    if cache and path.is_file():
        try:
            return ExhaustivePlan(**torch.load(path, weights_only=True))
        except Exception:  # a stale or damaged cache entry is recomputed
            pass
    probe = BatchedSimulator(cfg, 1, prefetch=False)
    layout = probe.layout
    probe.close()
    start = layout.uav_start_xy[0]
    half, step, g = layout.area_m / 2.0, cfg.scenario.step_m, cfg.baseline.grid_m
    xs, ys = _axis(start[0], half, step), _axis(start[1], half, step)
    if abs(g - step) < 1e-9:
        r = reward_map(cfg, xs, ys, seed, device)
    else:  # Monte Carlo on the coarse grid, bilinear onto the move grid
        cx, cy = _axis(start[0], half, g), _axis(start[1], half, g)
        r = bilinear(reward_map(cfg, cx, cy, seed, device), cx, cy, xs, ys)
    r = torch.where(legal_mask(cfg, layout, xs, ys), r, torch.tensor(float("-inf"), dtype=r.dtype))
    start_ij = (int(torch.argmin((ys - start[1]).abs())), int(torch.argmin((xs - start[0]).abs())))
    moves, ret = best_path(r, start_ij, cfg.scenario.slots)
    steps = torch.tensor(MOVES, dtype=torch.float64)[moves] * step
    path_xy = torch.as_tensor(start, dtype=torch.float64) + steps.cumsum(0)
    result = ExhaustivePlan(xs, ys, r, moves, path_xy, ret)
    if cache:
        buf = io.BytesIO()
        torch.save(result.__dict__, buf)
        atomic_write_bytes(path, buf.getvalue())
    return result


class ExhaustivePolicy(Policy):
    """Follow the exhaustive-search path; CSI-aware co-phasing and best lambda every slot."""

    name = "exhaustive"
    overrides = {"agents.phase_mode": "learned", "agents.trajectory": "learned"}

    def __init__(self, plan_seed: int = 0):
        self.plan_seed = plan_seed

    @classmethod
    def from_seed(cls, seed: int) -> ExhaustivePolicy:
        """The plan of Monte Carlo seed ``seed``: exhaustive search's plan varies with the
        seed like a training seed (the reproduction's figures)."""
        return cls(plan_seed=seed)

    def reset(self, sim: BatchedSimulator, seed: int) -> None:
        self.plan = plan(sim.cfg, self.plan_seed, sim.device)
        self.moves = self.plan.moves.to(sim.device)

    def act(self, sim: BatchedSimulator) -> Action:
        t = int(sim.t[0])  # every environment of a batch runs in lockstep
        move = self.moves[t].expand(sim.num_envs, 1)
        lam = sim.lambda_search if sim.cfg.system.access == "noma" else None
        return Action(move.contiguous(), sim.cophase, lam)
