"""Observations built from the simulator's state, batched over environments and agents.

Three views of the same state:

* :func:`joint_state` -- the paper's state (Sec. III-A, eq. 11) generalised to M UAVs:
  ``[x_m, y_m (2M), d(m, o) (M*O), lambda_i (I), R_u (U)]``, 9 values for the paper's setup.
  Positions are divided by L/2 (so they lie in [-1, 1]), distances by L; lambdas as applied
  (0 for a BS outside every cluster) and rates in bps/Hz as computed in the last slot (zeros
  before the first slot); with moving users (``scenario.user_mobility``) the user positions
  ``x_u/(L/2), y_u/(L/2)`` (2U) follow. It is the joint agent's observation and ``state()`` for
  the shared critic.
* :func:`uav_observations` -- ``[N, M, D_uav]``, one fixed-size local view per UAV agent.
* :func:`power_observations` -- ``[N, P, D_pow]``, one fixed-size local view per power agent
  (P = clustered BSs).

The local views have the same size whatever I, M, O and F are: each agent sees its own state and
the nearest few entities of each kind as offsets divided by :data:`LOCAL_SCALE_M`, with a
``present`` flag that is 0 for padding when fewer entities exist. So one shared policy per agent
type trains at one size and evaluates at another.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from marl_aris.config.schema import AgentsConfig

LOCAL_SCALE_M = 75.0
"""metres per unit of the local (per-entity) offsets: half the paper's 150 m area"""


def joint_state_dim(
    num_uavs: int, num_obstacles: int, num_cells: int, num_users: int, moving_users: bool = False
) -> int:
    """2M + M*O + I + U (paper: 2 + O + I + sum C_i + F = 9), + 2U with moving users."""
    users = num_users * (3 if moving_users else 1)
    return 2 * num_uavs + num_uavs * num_obstacles + num_cells + users


def joint_state(sim, rates: torch.Tensor | None = None, lam: torch.Tensor | None = None) -> torch.Tensor:
    """The paper's state for every environment, ``[N, 2M + M*O + I + U]`` float.

    Layout of one row: ``x_0/(L/2), y_0/(L/2), ..., x_{M-1}/(L/2), y_{M-1}/(L/2)``, then
    ``||p_m - p_o|| / L`` for m = 0..M-1 (outer) and o = 0..O-1 (inner, horizontal distance),
    then ``lambda_0..lambda_{I-1}``, then ``R_c0..R_c{I-1}, R_f0..R_f{F-1}`` in bps/Hz
    (``rates [N, U]`` instead of the last slot's when given, and ``lam [N, I]`` instead of the
    lambdas applied, as in every view below), then, with moving users only, ``x_u/(L/2),
    y_u/(L/2)`` of every user u (the layout's order).
    """
    rates = sim.rates if rates is None else rates
    lam = sim.lam if lam is None else lam
    N, L = sim.num_envs, sim.layout.area_m
    pos = sim.uav_xy / (L / 2.0)
    dist = (sim.uav_xy.unsqueeze(2) - sim.obstacles_xy.unsqueeze(1)).square().sum(-1).sqrt() / L
    parts = [pos.reshape(N, -1), dist.reshape(N, -1), lam, rates]
    if sim.mobile:
        parts.append((sim.user_xy / (L / 2.0)).reshape(N, -1))
    return torch.cat(parts, dim=-1)


@dataclass(frozen=True)
class LocalSizes:
    """How many neighbours of each kind a local observation holds (``agents.obs_*``)."""

    users: int
    obstacles: int
    uavs: int
    bs: int

    @classmethod
    def from_config(cls, cfg: AgentsConfig) -> LocalSizes:
        return cls(cfg.obs_users, cfg.obs_obstacles, cfg.obs_uavs, cfg.obs_bs)

    @property
    def uav_dim(self) -> int:
        """own position (2) + slot fraction (1) + obstacles (4 each) + users (5 each) + BSs
        (4 each) + other UAVs (3 each)."""
        return 3 + 4 * self.obstacles + 5 * self.users + 4 * self.bs + 3 * self.uavs

    @property
    def power_dim(self) -> int:
        """own lambda, partner lambda, own centre and edge rate (4) + offsets to own centre and
        edge user (4) + slot fraction (1) + nearest UAVs (3 each)."""
        return 9 + 3 * self.uavs


def _nearest(origin: torch.Tensor, points: torch.Tensor, k: int, exclude_self: bool = False):
    """Offsets to the k nearest ``points`` of each origin, padded.

    Args:
        origin: ``[N, A, 2]``; points: ``[N, B, 2]``.

    Returns:
        ``offset [N, A, k, 2]`` (0 for padding), ``index [N, A, k]`` long (clamped, valid where
        present), ``present [N, A, k]`` in origin's float dtype, 1 where an entity is there and
        0 for padding (a float: the observations concatenate it with the offsets, and a
        mixed-dtype concatenation costs twice a float one).
    """
    N, A = origin.shape[:2]
    B = points.shape[1]
    if k == 0:
        empty = origin.new_zeros(N, A, 0, 2)
        return empty, torch.zeros(N, A, 0, dtype=torch.long, device=origin.device), empty[..., 0]
    offset = points.unsqueeze(1) - origin.unsqueeze(2)  # [N, A, B, 2]
    d2 = offset.square().sum(-1)
    if exclude_self:
        d2 = d2 + torch.diag_embed(origin.new_full((A,), float("inf")))[:, :B]
    pad = k - B
    if pad > 0:
        d2 = torch.cat([d2, d2.new_full((N, A, pad), float("inf"))], -1)
    d2_k, idx = torch.topk(d2, k, dim=-1, largest=False, sorted=True)
    # padding is +inf (one comparison; isfinite costs several)
    present = (d2_k < float("inf")).to(origin.dtype)
    idx = idx.clamp_max(max(B - 1, 0))
    if B == 0:
        return origin.new_zeros(N, A, k, 2), idx, present
    off = torch.gather(offset, 2, idx.unsqueeze(-1).expand(-1, -1, -1, 2))
    return off * present.unsqueeze(-1), idx, present


def uav_observations(
    sim, sizes: LocalSizes, rates: torch.Tensor | None = None, lam: torch.Tensor | None = None
) -> torch.Tensor:
    """Local observation of every UAV agent, ``[N, M, sizes.uav_dim]`` float.

    Per UAV m, in order:

    * ``x_m/(L/2), y_m/(L/2)`` and ``t/T``;
    * nearest obstacles: ``dx, dy`` (/ LOCAL_SCALE_M), clearance ``(d - d_min) / LOCAL_SCALE_M``,
      present;
    * nearest users: ``dx, dy``, last rate R_u in bps/Hz, is-edge flag, present;
    * nearest BSs: ``dx, dy``, last lambda, present;
    * nearest other UAVs: ``dx, dy``, present.
    """
    N, M = sim.num_envs, sim.M
    s = LOCAL_SCALE_M
    L = sim.layout.area_m
    pos = sim.uav_xy
    t = (sim.t.to(pos.dtype) / sim.T).view(N, 1, 1).expand(N, M, 1)
    parts = [pos / (L / 2.0), t]

    off, _, present = _nearest(pos, sim.obstacles_xy, sizes.obstacles)
    clearance = (off.norm(dim=-1) - sim.cfg.scenario.forbidden_radius_m) / s * present
    parts += [_flat(torch.cat([off / s, clearance.unsqueeze(-1), present.unsqueeze(-1)], -1))]

    off, idx, present = _nearest(pos, sim.user_xy, sizes.users)
    rates = sim.rates if rates is None else rates
    rate = torch.gather(rates.unsqueeze(1).expand(N, M, -1), 2, idx) * present
    is_edge = (idx >= sim.I) * present
    parts += [
        _flat(torch.cat([off / s, rate.unsqueeze(-1), is_edge.unsqueeze(-1), present.unsqueeze(-1)], -1))
    ]

    off, idx, present = _nearest(pos, sim.bs_xy, sizes.bs)
    lam = sim.lam if lam is None else lam
    lam = torch.gather(lam.unsqueeze(1).expand(N, M, -1), 2, idx) * present
    parts += [_flat(torch.cat([off / s, lam.unsqueeze(-1), present.unsqueeze(-1)], -1))]

    off, _, present = _nearest(pos, pos, sizes.uavs, exclude_self=True)
    parts += [_flat(torch.cat([off / s, present.unsqueeze(-1)], -1))]
    return torch.cat(parts, -1)


def power_observations(
    sim, sizes: LocalSizes, rates: torch.Tensor | None = None, lam: torch.Tensor | None = None
) -> torch.Tensor:
    """Local observation of every power agent (one per clustered BS), ``[N, P, power_dim]``.

    Per clustered BS i (cluster f), in order: own lambda_i, the mean lambda of the other BSs of
    its cluster (own lambda when alone), last rates R_ci and R_f in bps/Hz, offsets BS -> own
    centre user and BS -> edge user f (/ LOCAL_SCALE_M), ``t/T``, then the nearest UAVs as
    ``dx, dy, present``.
    """
    N = sim.num_envs
    s = LOCAL_SCALE_M
    c = _power_constants(sim)
    bs_t, P = c.bs, c.num_agents
    applied = sim.lam if lam is None else lam
    lam = applied[:, bs_t]  # [N, P]
    partner = torch.where(c.has_others, (applied @ c.others_t) / c.count, lam)
    rates = sim.rates if rates is None else rates
    r_c = rates[:, bs_t]
    r_f = rates[:, c.edge_user]
    bs_xy = sim.bs_xy[:, bs_t]  # [N, P, 2]
    to_c = (sim.user_xy[:, bs_t] - bs_xy) / s
    to_f = (sim.user_xy[:, c.edge_user] - bs_xy) / s
    t = (sim.t.to(lam.dtype) / sim.T).view(N, 1).expand(N, P)
    off, _, present = _nearest(bs_xy, sim.uav_xy, sizes.uavs)
    uavs = _flat(torch.cat([off / s, present.unsqueeze(-1)], -1))
    scalars = torch.stack([lam, partner, r_c, r_f], -1)
    return torch.cat([scalars, to_c, to_f, t.unsqueeze(-1), uavs], -1)


@dataclass(frozen=True)
class _PowerConstants:
    """What :func:`power_observations` needs of the cluster structure (fixed per simulator)."""

    num_agents: int
    bs: torch.Tensor  # [P] long, BS index of each power agent
    edge_user: torch.Tensor  # [P] long, user index of its cluster's edge user
    others_t: torch.Tensor  # [I, P] float, the other BSs of its cluster (transposed view)
    count: torch.Tensor  # [P] float, how many (at least 1)
    has_others: torch.Tensor  # [P] bool


def _power_constants(sim) -> _PowerConstants:
    """The simulator's :class:`_PowerConstants`, built on first use and kept on ``sim`` (its
    layout's cluster structure never changes; resampled layouts keep it too)."""
    c = getattr(sim, "_power_obs_constants", None)
    if c is not None:
        return c
    with torch.inference_mode(False), torch.no_grad():
        bs = sim.layout.clustered_bs
        cluster = torch.as_tensor(sim.layout.cluster_of_bs[bs], device=sim.device)
        bs_t = torch.as_tensor(bs, device=sim.device)
        P = len(bs)
        others = sim.membership[cluster].to(sim.dtype)  # [P, I]
        others[torch.arange(P, device=sim.device), bs_t] = 0.0
        count = others.sum(-1)
        c = _PowerConstants(P, bs_t, sim.I + cluster, others.t(), count.clamp_min(1.0), count > 0)
    sim._power_obs_constants = c
    return c


def _flat(x: torch.Tensor) -> torch.Tensor:
    """``[N, A, k, d]`` -> ``[N, A, k*d]``."""
    return x.flatten(-2)
