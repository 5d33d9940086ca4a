"""What the agents see of the city: each UAV's nearest buildings, and the whole city as a grid.

Two views of the simulator's buildings (its boxes ``sim.boxes``, redrawn per episode with
``scenario.resample_layout``), both of a fixed size whatever the area and the number of
buildings, so that one policy and one critic serve every city:

* :func:`nearest_buildings` (``agents.obs_buildings`` = n_b): per UAV the n_b buildings whose
  footprints are nearest to it, nearest first, each as ``dx, dy, width, depth, height,
  present`` (:data:`BUILDING_FEATURES`). Every UAV agent reads its own; the joint agent and the
  critic read every UAV's.
* :func:`city_grid` (``agents.state_city_grid`` = G): the area cut into G x G square cells, the
  built volume over each per unit of its area (its mean building height); the critic's state
  holds it (and so does the joint agent's observation, the paper's state).

Lengths are in units of :data:`~marl_aris.sim.observations.LOCAL_SCALE_M` (s = 75 m) as in
the other local views. A seen building's height is measured from the flight altitude H_R
(``scenario.uav_height_m``), ``(h - H_R) / s``, so that a value >= 0 marks a building that
forbids flight over its footprint; a grid cell's mean height from the ground (0: open
ground). Neither view holds any channel state nor a line-of-sight flag: only the geometry a
3-D map gives (where each building stands and how tall it is).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from marl_aris.scenario.city import CITIES
from marl_aris.sim.observations import LOCAL_SCALE_M

if TYPE_CHECKING:
    from marl_aris.config import Config
    from marl_aris.sim.simulator import BatchedSimulator

BUILDING_FEATURES = 6
"""values per seen building: ``dx, dy`` (footprint centre minus UAV, / s), ``width, depth``
(footprint extent along x and y, / s), ``(h - H_R) / s``, present (1, or 0 for padding)"""


def city_dims(cfg: Config, num_uavs: int) -> tuple[int, int]:
    """``(uav, state)``: the values the city adds to one UAV agent's observation
    (n_b * :data:`BUILDING_FEATURES`) and to the critic's state (and the joint agent's
    observation): every UAV's nearest buildings then the G^2 grid cells."""
    a = cfg.agents
    uav = BUILDING_FEATURES * a.obs_buildings
    return uav, num_uavs * uav + a.state_city_grid**2


def _footprints(boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``boxes [N, B, 6]`` (x0, y0, 0, x1, y1, h) -> ``lo [N, B, 2]``, ``hi [N, B, 2]`` corners
    and ``real [N, B]`` bool (padding boxes have zero width:
    :func:`~marl_aris.physics.blockage.pad_boxes`; every real footprint has width > 0)."""
    lo, hi = boxes[..., 0:2], boxes[..., 3:5]
    return lo, hi, hi[..., 0] > lo[..., 0]


def nearest_buildings(sim: BatchedSimulator, k: int) -> torch.Tensor:
    """The ``k`` buildings nearest to every UAV, ``[N, M, k, 6]`` in the simulator's dtype.

    Distance is horizontal, from the UAV to the building's footprint (0 over it), so that a
    large building beside a UAV comes before a small one whose centre is nearer. Per building
    (:data:`BUILDING_FEATURES`): ``(x_b - x_m) / s, (y_b - y_m) / s`` (footprint centre),
    ``w_b / s, d_b / s``, ``(h_b - H_R) / s``, present; slots beyond the buildings there are
    (every slot without a city) are zeros with present 0.
    s = :data:`~marl_aris.sim.observations.LOCAL_SCALE_M`.
    """
    N, M = sim.num_envs, sim.M
    pos = sim.uav_xy  # [N, M, 2]
    if k == 0:
        return pos.new_zeros(N, M, 0, BUILDING_FEATURES)
    s = LOCAL_SCALE_M
    lo, hi, real = _footprints(sim.boxes)
    B = lo.shape[1]
    p = pos.unsqueeze(2)  # [N, M, 1, 2]
    gap = (lo.unsqueeze(1) - p).clamp_min(0.0) + (p - hi.unsqueeze(1)).clamp_min(0.0)  # [N, M, B, 2]
    d2 = gap.square().sum(-1).masked_fill(~real.unsqueeze(1), float("inf"))  # [N, M, B]
    if k > B:
        d2 = torch.cat([d2, d2.new_full((N, M, k - B), float("inf"))], -1)
    d2_k, idx = torch.topk(d2, k, dim=-1, largest=False, sorted=True)  # [N, M, k]
    present = (d2_k < float("inf")).to(pos.dtype)
    if B == 0:
        return torch.cat([pos.new_zeros(N, M, k, BUILDING_FEATURES - 1), present.unsqueeze(-1)], -1)
    H = sim.cfg.scenario.uav_height_m
    centre, size = (lo + hi) / 2.0, hi - lo
    table = torch.cat([centre, size, sim.boxes[..., 5:6] - H], -1)  # [N, B, 5]
    idx = idx.clamp_max(B - 1)
    seen = torch.gather(table.unsqueeze(1).expand(N, M, B, 5), 2, idx.unsqueeze(-1).expand(N, M, k, 5))
    seen = torch.cat([seen[..., :2] - p, seen[..., 2:]], -1) / s
    return torch.cat([seen * present.unsqueeze(-1), present.unsqueeze(-1)], -1)


def city_grid(sim: BatchedSimulator, G: int) -> torch.Tensor:
    """The city as a ``G x G`` grid over the area, ``[N, G * G]`` in the simulator's dtype.

    The square ``[-L/2, L/2]^2`` is cut into G x G equal cells, row-major from the south-west
    corner (cell ``(r, c)`` at index ``r G + c`` spans ``y`` in ``[-L/2 + r L/G, -L/2 + (r+1)
    L/G]`` and ``x`` likewise by c). Each cell holds the built volume over it per unit of its
    ground area, ``sum_b h_b |footprint_b & cell| / |cell|`` (the mean building height over
    the cell where footprints do not overlap: 0 over open ground, h over a cell inside a
    building of height h), divided by s = :data:`~marl_aris.sim.observations.LOCAL_SCALE_M`.
    A cell wider than a street still reads its built-up share, which a tallest-building value
    would hide. One batched product of the footprints' overlaps along x and along y.
    """
    lo, hi, real = _footprints(sim.boxes)
    L = sim.layout.area_m
    edges = torch.linspace(-L / 2.0, L / 2.0, G + 1, dtype=lo.dtype, device=lo.device)
    # [N, B, G, 2]: length of each footprint's overlap with each cell's extent along x and y
    overlap = (
        torch.minimum(hi.unsqueeze(2), edges[1:, None]) - torch.maximum(lo.unsqueeze(2), edges[:-1, None])
    ).clamp_min(0.0)
    h = sim.boxes[..., 5] * real  # [N, B] metres, 0 for padding
    volume = (overlap[..., 1] * h.unsqueeze(-1)).transpose(1, 2) @ overlap[..., 0]  # [N, G(r), G(c)] m^3
    cell = (L / G) ** 2
    return (volume / (cell * LOCAL_SCALE_M)).flatten(1)


def building_limits(sim: BatchedSimulator) -> tuple[float, float, float]:
    """``(reach, side, height)`` in metres: bounds of what :func:`nearest_buildings` can see in
    ``sim`` over every layout it can draw: the largest ``|x|`` or ``|y|`` of a footprint centre,
    the largest footprint side and the tallest building (``inf`` for a drawn city: Rayleigh
    heights are unbounded). The observation spaces are built from them."""
    sc = sim.cfg.scenario
    b = sim.layout.buildings  # [B, 5]
    reach = float(abs(b[:, :2]).max()) if len(b) else 0.0
    side = float(b[:, 2:4].max()) if len(b) else 0.0
    height = float(b[:, 4].max()) if len(b) else 0.0
    if sc.resample_layout and sc.buildings is None and sc.city != "none":
        W = CITIES[sc.city].width_m  # centres strictly within L/2 + W/2 (draw_city)
        reach, side, height = max(reach, sim.layout.area_m / 2.0 + W / 2.0), max(side, W), float("inf")
    return reach, side, height
