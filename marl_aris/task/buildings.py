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

from dataclasses import dataclass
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


@dataclass(frozen=True)
class Footprints:
    """The buildings of every environment as the views read them, from the simulator's boxes.

    Attributes:
        lo, hi: ``[N, B, 2]`` south-west and north-east footprint corners, metres.
        real: ``[N, B]`` bool, false for padding (a zero-width box:
            :func:`~marl_aris.physics.blockage.pad_boxes`; every real footprint has width > 0).
        table: ``[N, B, 5]`` centre x, y, width, depth (metres) and height above the flight
            altitude ``h - H_R`` (metres) of every building.
        half: ``[N, B, 2]`` half the width and depth, metres.
        height: ``[N, B]`` h in metres, 0 for padding.
    """

    lo: torch.Tensor
    hi: torch.Tensor
    real: torch.Tensor
    table: torch.Tensor
    half: torch.Tensor
    height: torch.Tensor

    @classmethod
    def of(cls, boxes: torch.Tensor, uav_height_m: float) -> Footprints:
        """From ``boxes [N, B, 6]`` (x0, y0, 0, x1, y1, h) and H_R."""
        lo, hi = boxes[..., 0:2].contiguous(), boxes[..., 3:5].contiguous()
        real = hi[..., 0] > lo[..., 0]
        h = boxes[..., 5]
        table = torch.cat([(lo + hi) / 2.0, hi - lo, (h - uav_height_m).unsqueeze(-1)], -1)
        return cls(lo, hi, real, table, table[..., 2:4] / 2.0, h * real)


def nearest_buildings(uav_xy: torch.Tensor, fp: Footprints, k: int) -> torch.Tensor:
    """The ``k`` buildings nearest to every UAV at ``uav_xy [N, M, 2]``, ``[N, M, k, 6]`` in
    its dtype.

    Distance is horizontal, from the UAV to the building's footprint (0 over it), so that a
    large building beside a UAV comes before a small one whose centre is nearer. Per building
    (:data:`BUILDING_FEATURES`): ``(x_b - x_m) / s, (y_b - y_m) / s`` (footprint centre),
    ``w_b / s, d_b / s``, ``(h_b - H_R) / s``, present; slots beyond the buildings there are
    (every slot without a city) are zeros with present 0.
    s = :data:`~marl_aris.sim.observations.LOCAL_SCALE_M`.
    """
    N, M = uav_xy.shape[:2]
    B = fp.lo.shape[1]
    if k == 0:
        return uav_xy.new_zeros(N, M, 0, BUILDING_FEATURES)
    p = uav_xy.unsqueeze(2)  # [N, M, 1, 2]
    gap = ((p - fp.table[..., :2].unsqueeze(1)).abs() - fp.half.unsqueeze(1)).clamp_min(0.0)  # [N, M, B, 2]
    d2 = gap.square().sum(-1).masked_fill(~fp.real.unsqueeze(1), float("inf"))  # [N, M, B]
    if k > B:
        d2 = torch.cat([d2, d2.new_full((N, M, k - B), float("inf"))], -1)
    d2_k, idx = torch.topk(d2, k, dim=-1, largest=False, sorted=True)  # [N, M, k]
    present = (d2_k < float("inf")).to(uav_xy.dtype).unsqueeze(-1)
    if B == 0:
        return torch.cat([uav_xy.new_zeros(N, M, k, BUILDING_FEATURES - 1), present], -1)
    idx = idx.clamp_max(B - 1).view(N, M * k, 1).expand(N, M * k, 5)
    seen = torch.gather(fp.table, 1, idx).view(N, M, k, 5)
    origin = torch.cat([p, p.new_zeros(N, M, 1, 3)], -1)  # the UAV, for the centre offsets
    return torch.cat([(seen - origin) * (present / LOCAL_SCALE_M), present], -1)


def city_grid(fp: Footprints, area_m: float, G: int) -> torch.Tensor:
    """The city as a ``G x G`` grid over the area, ``[N, G * G]`` in the footprints' dtype.

    The square ``[-L/2, L/2]^2`` (L = ``area_m``) is cut into G x G equal cells, row-major from
    the south-west corner (cell ``(r, c)`` at index ``r G + c`` spans ``y`` in
    ``[-L/2 + r L/G, -L/2 + (r+1) L/G]`` and ``x`` likewise by c). Each cell holds the built
    volume over it per unit of its ground area, ``sum_b h_b |footprint_b & cell| / |cell|``
    (the mean building height over the cell where footprints do not overlap: 0 over open
    ground, h over a cell inside a building of height h), divided by
    s = :data:`~marl_aris.sim.observations.LOCAL_SCALE_M`. A cell wider than a street still
    reads its built-up share, which a tallest-building value would hide. One batched product
    of the footprints' overlaps along x and along y.
    """
    L = area_m
    edges = torch.linspace(-L / 2.0, L / 2.0, G + 1, dtype=fp.lo.dtype, device=fp.lo.device)
    # [N, 2, B, G]: length of each footprint's overlap with each cell's extent along x and y
    lo, hi = fp.lo.transpose(1, 2).unsqueeze(-1), fp.hi.transpose(1, 2).unsqueeze(-1)
    overlap = (torch.minimum(hi, edges[1:]) - torch.maximum(lo, edges[:-1])).clamp_min(0.0)
    rows = (overlap[:, 1] * fp.height.unsqueeze(-1)).transpose(1, 2).contiguous()  # [N, G(r), B]
    volume = torch.bmm(rows, overlap[:, 0].contiguous())  # [N, G(r), G(c)] m^3
    return (volume / ((L / G) ** 2 * LOCAL_SCALE_M)).flatten(1)


class CityView:
    """What the agents of one simulator see of its city, each part computed once per change:
    the :class:`Footprints` and the grid (``agents.state_city_grid``) when the buildings change
    (at a reset with ``scenario.resample_layout``), the nearest buildings
    (``agents.obs_buildings``) when the UAVs move, so that the observations and the state of
    one slot share them. A change is found by comparing the simulator's boxes and UAV
    positions with copies of the last ones (``N B`` and ``N M`` values)."""

    def __init__(self, sim: BatchedSimulator):
        self.sim = sim
        a = sim.cfg.agents
        self.k, self.G = a.obs_buildings, a.state_city_grid
        self._boxes: torch.Tensor | None = None
        self._fp: Footprints | None = None
        self._grid: torch.Tensor | None = None
        self._uav_xy: torch.Tensor | None = None
        self._nearest: torch.Tensor | None = None

    def footprints(self) -> Footprints:
        """The current buildings' :class:`Footprints`."""
        boxes = self.sim.boxes
        if self._fp is None or self._boxes is None or not torch.equal(self._boxes, boxes):
            self._boxes = boxes.clone()
            self._fp = Footprints.of(boxes, self.sim.cfg.scenario.uav_height_m)
            self._grid = self._uav_xy = None
        return self._fp

    def nearest(self) -> torch.Tensor | None:
        """``[N, M, k, 6]`` :func:`nearest_buildings` of the UAVs now, or None with k = 0."""
        if not self.k:
            return None
        fp, xy = self.footprints(), self.sim.uav_xy
        if self._nearest is None or self._uav_xy is None or not torch.equal(self._uav_xy, xy):
            self._uav_xy = xy.clone()
            self._nearest = nearest_buildings(xy, fp, self.k)
        return self._nearest

    def grid(self) -> torch.Tensor | None:
        """``[N, G^2]`` :func:`city_grid` of the buildings now, or None with G = 0."""
        if not self.G:
            return None
        fp = self.footprints()
        if self._grid is None:
            self._grid = city_grid(fp, self.sim.layout.area_m, self.G)
        return self._grid


def building_limits(sim: BatchedSimulator) -> tuple[float, float, float]:
    """``(reach, side, height)`` in metres: bounds of what :func:`nearest_buildings` can see in
    ``sim`` over every layout it can draw: the largest ``|x|`` or ``|y|`` of a footprint centre,
    the largest footprint side and the tallest building (``inf`` for a city redrawn every
    episode, ``resample_layout``: Rayleigh heights are unbounded; else those of the layout's
    buildings). The observation spaces are built from them."""
    sc = sim.cfg.scenario
    b = sim.layout.buildings  # [B, 5]
    reach = float(abs(b[:, :2]).max()) if len(b) else 0.0
    side = float(b[:, 2:4].max()) if len(b) else 0.0
    height = float(b[:, 4].max()) if len(b) else 0.0
    if sc.resample_layout and sc.buildings is None and sc.city != "none":
        W = CITIES[sc.city].width_m  # centres strictly within L/2 + W/2 (draw_city)
        reach, side, height = max(reach, sim.layout.area_m / 2.0 + W / 2.0), max(side, W), float("inf")
    return reach, side, height
