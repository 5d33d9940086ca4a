"""What the agents of a task observe and the priors they are handed, from the simulator's state.

The views themselves (the joint state, the local views) are built by
:mod:`marl_aris.sim.observations`; here the task decides which the actors read (the actor-input
switches ``agents.actor_rates`` / ``agents.actor_lambdas``, the agent-id features), adds what
the agents see of the city (:mod:`marl_aris.task.buildings`: ``agents.obs_buildings``,
``agents.state_city_grid``) and the priors of the config (``agents.move_prior``, the move mask
``agents.mask_illegal_moves``, ``agents.lam_prior``). Every face reads them through
:class:`~marl_aris.task.Task`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from marl_aris.physics.mobility import HOVER, NUM_MOVES
from marl_aris.sim.observations import (
    LocalSizes,
    joint_state,
    power_observations,
    uav_observations,
)
from marl_aris.spec import GroupSpec
from marl_aris.task.los import search_lambdas

if TYPE_CHECKING:
    from marl_aris.sim.simulator import BatchedSimulator
    from marl_aris.task.buildings import CityView


ACTOR_LAMBDA = 0.75
"""the lambda the actors read with ``agents.actor_lambdas: false`` (the middle of (0.5, 1))"""


def joint_view(
    sim: BatchedSimulator,
    city: CityView,
    rates: torch.Tensor | None = None,
    lam: torch.Tensor | None = None,
) -> torch.Tensor:
    """``[N, S]`` the joint view: the critic's state, and the joint agent's observation.

    :func:`~marl_aris.sim.observations.joint_state` (the paper's state; ``rates`` and ``lam``
    replace the last slot's as there), then with ``agents.obs_buildings`` = n_b > 0 every UAV's
    nearest buildings (:func:`~marl_aris.task.buildings.nearest_buildings`, UAV by UAV, M n_b
    6 values), then with ``agents.state_city_grid`` = G > 0 the city grid
    (:func:`~marl_aris.task.buildings.city_grid`, G^2 values); ``city`` is the simulator's
    :class:`~marl_aris.task.buildings.CityView`."""
    x = joint_state(sim, rates, lam)
    nearest, grid = city.nearest(), city.grid()
    if nearest is None and grid is None:
        return x
    parts = [x] if nearest is None else [x, nearest.flatten(1)]
    return torch.cat(parts if grid is None else [*parts, grid], -1)


def observations(
    sim: BatchedSimulator, groups: dict[str, GroupSpec], city: CityView
) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, obs_dim]`` observations of ``sim``'s current state (``groups`` of its
    contract, ``city`` its :class:`~marl_aris.task.buildings.CityView`); with
    ``agents.actor_rates: false`` the last slot's rates read as 0, with
    ``agents.actor_lambdas: false`` the last slot's lambdas as 0.75 (the critic's
    :func:`joint_view` keeps both). The joint agent reads :func:`joint_view`; a UAV agent its
    local view (:func:`~marl_aris.sim.observations.uav_observations`) followed, with
    ``agents.obs_buildings`` = n_b > 0, by its n_b nearest buildings
    (:func:`~marl_aris.task.buildings.nearest_buildings`, 6 n_b values)."""
    a = sim.cfg.agents
    rates = None if a.actor_rates else torch.zeros_like(sim.rates)
    lam = None if a.actor_lambdas else torch.full_like(sim.lam, ACTOR_LAMBDA)
    if "joint" in groups:
        return {"joint": joint_view(sim, city, rates, lam).unsqueeze(1)}
    sizes = LocalSizes.from_config(sim.cfg.agents)
    uav = uav_observations(sim, sizes, rates, lam)
    nearest = city.nearest()
    if nearest is not None:
        uav = torch.cat([uav, nearest.flatten(2)], -1)
    obs = {"uav": uav, "power": power_observations(sim, sizes, rates, lam)}
    if sim.cfg.agents.agent_id_features:
        for name, x in obs.items():
            A = x.shape[1]
            eye = torch.eye(A, dtype=x.dtype, device=x.device).expand(x.shape[0], A, A)
            obs[name] = torch.cat([x, eye], -1)
    return obs


MASK_LOGIT = -20.0
"""prior logit (nats) of a masked move (``agents.mask_illegal_moves``): probability below 1e-8
beside a legal move, finite so that log-probabilities and entropies stay finite"""


def prior_logits(sim: BatchedSimulator, groups: dict[str, GroupSpec]) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, H, n]`` float32 prior logits of the moves, for the groups whose spec has
    ``prior_logits`` (none else), the sum of: ``agents.move_prior: edge_users``,
    ``agents.move_prior_logit`` on each UAV's greedy legal unit move toward the edge user
    assigned to it (:meth:`~marl_aris.sim.BatchedSimulator.edge_targets`,
    :meth:`~marl_aris.sim.BatchedSimulator.moves_toward`: the ``los`` baseline's ``edge_users``
    path, from the positions only), or ``hover``, that logit on hovering (``los``'s default
    path), 0 on the other moves; ``agents.mask_illegal_moves``, :data:`MASK_LOGIT` on the moves
    that would be cancelled (:meth:`~marl_aris.sim.BatchedSimulator.legal_moves`). In joint mode
    the M heads of the one agent, per entity the one head of each UAV agent."""
    names = [name for name, g in groups.items() if g.prior_logits]
    if not names:
        return {}
    a = sim.cfg.agents
    prior = torch.zeros(sim.num_envs, sim.M, NUM_MOVES, device=sim.device)  # [N, M, n]
    if a.move_prior == "edge_users":
        move = sim.moves_toward(sim.edge_targets())  # [N, M]
        prior += F.one_hot(move, NUM_MOVES).float().mul_(a.move_prior_logit)
    elif a.move_prior == "hover":
        prior[..., HOVER] += a.move_prior_logit
    if a.mask_illegal_moves:
        prior.masked_fill_(~sim.legal_moves(), MASK_LOGIT)
    return {name: prior.unsqueeze(1) if name == "joint" else prior.unsqueeze(2) for name in names}


def prior_means(
    sim: BatchedSimulator, groups: dict[str, GroupSpec], clustered_bs: tuple[int, ...]
) -> dict[str, torch.Tensor]:
    """group -> ``[N, A, C]`` float32 prior means of the pre-actions, for the groups whose spec
    has ``prior_means`` (``agents.lam_prior``; none else; ``clustered_bs`` the BS of every power
    agent): ``los`` puts on each lambda the pre-action
    (:meth:`~marl_aris.spec.GroupSpec.pre_action`) of the ``los`` baseline's constant for that
    lambda's BS (:func:`~marl_aris.task.los.search_lambdas`, on its own noise stream
    ``baseline.los_search_seed``, never an evaluation episode), 0 on the angles; per entity one
    lambda per power agent, in joint mode the P lambdas of the one agent. The search simulates
    ``baseline.los_search_episodes`` episodes: call it once per env or evaluation, not per slot."""
    names = [name for name, g in groups.items() if g.prior_means]
    if not names:
        return {}
    lam = search_lambdas(sim.cfg).float().cpu()[list(clustered_bs)]  # [P], agents' order
    out = {}
    for name in names:
        g = groups[name]
        u = g.pre_action(lam).to(sim.device)  # [P]
        A = g.num_agents
        mean = torch.zeros(A, g.cont_dim, device=sim.device)
        mean[:, g.num_angles :] = u.view(A, g.num_bounded)
        out[name] = mean.expand(sim.num_envs, A, g.cont_dim)
    return out
