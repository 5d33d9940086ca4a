"""A native batched TorchRL environment over the batched simulator (as VMAS offers one).

:class:`ArisTorchRLEnv` is a TorchRL ``EnvBase`` with ``batch_size = [N]``: N environments of
one config stepped together by :class:`~marl_aris.sim.BatchedSimulator`, with the same
:class:`~marl_aris.task.Task` as the training :class:`~marl_aris.envs.VectorEnv`: the same
observations, priors, per-agent rewards and decoding of actions
(:meth:`~marl_aris.task.Task.decode`).
TorchRL (``pip install 'marl-aris[torchrl]'``) is imported by this module only; ``import
marl_aris`` does not need it.

Keys (A agents of a group, ``G`` a learning group of the contract: ``power`` and ``uav`` with
``agents.mode: per_entity``, ``joint`` with ``agents.mode: joint``; a group with nothing to decide
or no agents is left out):

=============================  ==================  =========================================
key                            shape / dtype       content
=============================  ==================  =========================================
``(G, "observation")``         ``[N, A, D]`` f32   the group's observations (the VectorEnv's)
``(G, "action")``              ``[N, A, H + C]``   the group's flat action (below)
``(G, "reward")``              ``[N, A, 1]`` f32   each agent's reward: its own where the
                                                   group has one (``power`` with
                                                   ``agents.power_credit: served``), else
                                                   the team reward of eq. 12
``(G, "prior_logits")``        ``[N, A, H, 5]`` f32 prior logits of the moves (groups with
                                                   ``prior_logits``: ``agents.mask_illegal_moves``)
``(G, "prior_means")``         ``[N, A, C]`` f32   prior means of the continuous values
                                                   (groups with ``prior_means``:
                                                   ``agents.lam_prior``)
``state``                      ``[N, S]`` f32      global state, the joint observation (eq. 11)
``done``, ``terminated``,      ``[N, 1]`` bool     the episode reached T = ``scenario.slots``
``truncated``                                      slots (``terminated`` is always False)
``("info", "sum_rate")``       ``[N]`` f32         R_sum of the slot, bps/Hz
``("info", "rates")``          ``[N, U]`` f32      R_u (c0.., f0..), bps/Hz
``("info", "qos_violation")``  ``[N, U]`` bool     zeta_u
``("info", "safety_violation")`` ``[N, M]`` bool   xi_m (move cancelled)
``("info", "sic_ok")``         ``[N, F]`` bool     SIC holds for edge user f
``("info", "lam")``            ``[N, I]`` f32      lambdas applied (0 at unclustered BSs)
``("info", "t")``              ``[N]`` int64       slots elapsed in the episode
=============================  ==================  =========================================

**One action entry per group** (BenchMARL's MAPPO, IPPO and MASAC need it): the group's H
discrete decisions (UAV moves) and C continuous values (phase parameters, lambdas) are one
bounded float vector ``[H + C]``, the contract's flat action (:func:`~marl_aris.spec.flat_bounds`,
:func:`~marl_aris.spec.split_flat`): entry h < H is the *continuous encoding of the move*, a
value x in ``[0, 5]`` selecting move ``min(floor(x), 4)`` (0 left, 1 right, 2 down, 3 up, 4 hover),
then the C values in the group's own bounds (phases in [-pi, pi], lambdas in [0.5, 1]). A value
outside the spec (NaN included) raises ``ValueError`` naming the group, as in every other env of
the package.

``render(mode="rgb_array")`` draws environment 0 from above (as the Gymnasium and PettingZoo
envs' ``rgb_array``), so BenchMARL's evaluation videos work.

Episodes end by truncation only. The env does not reset itself: TorchRL's collectors and
``rollout`` call ``reset`` with a ``"_reset"`` mask [N, 1] for the finished environments (all of
them together, since every episode lasts T slots), which starts new episodes there only.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from marl_aris.config.loader import MAX_SIZES, ConfigSource
from marl_aris.envs.single import env_config
from marl_aris.sim.simulator import BatchedSimulator
from marl_aris.spec import flat_bounds, split_flat
from marl_aris.task import Task


class ArisTorchRLEnv(EnvBase):
    """N environments of a config as one batched TorchRL env (module docstring).

    Args:
        config: a YAML path, a nested dict or a :class:`~marl_aris.config.Config` (None: the
            paper's defaults).
        overrides: ``{"dotted.key": value}`` (or ``["key=value", ...]``), as ``--set``.
        num_envs: N, the batch size.
        device: torch device of the simulator and of every tensor handed out.
        seed: seed of the noise stream until :meth:`set_seed` (default ``train.seed``).

    Attributes:
        sim: the :class:`~marl_aris.sim.BatchedSimulator`.
        groups: the learning groups of the contract in the env (group -> GroupSpec).
        group_map: group -> agent names (BenchMARL's and TorchRL's MARL convention).
    """

    batch_locked = True

    def __init__(
        self,
        config: ConfigSource = None,
        overrides: dict | list[str] | None = None,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ):
        cfg = env_config(config, overrides)  # applies MARL_ARIS_THREADS
        top = MAX_SIZES["train.num_envs"]
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= top:
            raise ValueError(
                f"num_envs must be an integer in 1..{top:,} (as train.num_envs), got {num_envs!r}"
            )
        seed = cfg.train.seed if seed is None else seed
        sim = BatchedSimulator(cfg, num_envs, device, seed=seed)
        super().__init__(device=sim.device, batch_size=torch.Size([num_envs]))
        self.cfg, self.sim, self.num_envs = cfg, sim, num_envs
        self._next_seed: int | None = seed
        """the seed of the next full reset (the constructor's, or :meth:`set_seed`'s): the
        first episode is the simulator's first, as the VectorEnv's (with
        ``resample_layout`` its layout too), not the one after"""
        self.task = Task(cfg, sim)
        self.contract = self.task.contract
        self.groups = {name: g for name, g in self.contract.learning_groups.items() if g.num_agents}
        self.task.prior_means()  # constant: searched once, here
        self.group_map = {name: list(g.agents) for name, g in self.groups.items()}
        self._frames = None  # render()'s FrameRenderer, from its first call on
        self._make_specs()

    # -- specs ----------------------------------------------------------------------------------

    def _make_specs(self) -> None:
        N, dev, s = self.num_envs, self.device, self.sim
        f32 = torch.float32
        obs, act, rew = {}, {}, {}
        self._bounds: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        for name, g in self.groups.items():
            A = g.num_agents
            keys = {"observation": Unbounded((N, A, g.obs_dim), dtype=f32, device=dev)}
            if g.prior_logits:
                keys["prior_logits"] = Unbounded((N, A, g.num_heads, g.num_choices), dtype=f32, device=dev)
            if g.prior_means:
                keys["prior_means"] = Unbounded((N, A, g.cont_dim), dtype=f32, device=dev)
            obs[name] = Composite(**keys, shape=(N, A))
            low, high = flat_bounds(g, f32, dev)
            self._bounds[name] = (low, high)
            act[name] = Composite(
                action=Bounded(
                    low.expand(N, A, -1), high.expand(N, A, -1), (N, A, low.numel()), dtype=f32, device=dev
                ),
                shape=(N, A),
            )
            rew[name] = Composite(reward=Unbounded((N, A, 1), dtype=f32, device=dev), shape=(N, A))
        U, M, F, I = s.U, s.M, s.F, s.I
        info = Composite(
            sum_rate=Unbounded((N,), dtype=f32, device=dev),
            rates=Unbounded((N, U), dtype=f32, device=dev),
            qos_violation=Categorical(2, (N, U), dtype=torch.bool, device=dev),
            safety_violation=Categorical(2, (N, M), dtype=torch.bool, device=dev),
            sic_ok=Categorical(2, (N, F), dtype=torch.bool, device=dev),
            lam=Unbounded((N, I), dtype=f32, device=dev),
            t=Unbounded((N,), dtype=torch.int64, device=dev),
            shape=(N,),
        )
        S = self.task.state_dim  # the env's own state (moving users add their positions)
        self.observation_spec = Composite(
            **obs, state=Unbounded((N, S), dtype=f32, device=dev), info=info, shape=(N,)
        )
        self.action_spec = Composite(**act, shape=(N,))
        self.reward_spec = Composite(**rew, shape=(N,))
        flag = lambda: Categorical(2, (N, 1), dtype=torch.bool, device=dev)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(N,))

    # -- observations -----------------------------------------------------------------------------

    def _observe(self) -> TensorDict:
        """A new tensordict with every group's observations and priors (batch ``[N, A]``) and
        the state."""
        task, f32 = self.task, torch.float32
        obs, logits, means = task.observations(), task.prior_logits(), task.prior_means()
        N, dev = self.num_envs, self.device
        groups = {}
        for name, g in self.groups.items():
            keys = {"observation": obs[name].to(f32)}
            if name in logits:
                keys["prior_logits"] = logits[name].to(f32)
            if name in means:
                keys["prior_means"] = means[name].to(f32)
            groups[name] = TensorDict(keys, batch_size=[N, g.num_agents], device=dev)
        out = TensorDict(groups, batch_size=[N], device=dev)
        out["state"] = task.state().to(f32)
        return out

    def _info(self, step=None) -> TensorDict:
        s, N, dev, f32 = self.sim, self.num_envs, self.device, torch.float32
        if step is None:  # before the first slot: as SingleEnv.reset_info
            z = lambda *shape, dtype=f32: torch.zeros(N, *shape, dtype=dtype, device=dev)  # noqa: E731
            vals = dict(
                sum_rate=z(),
                rates=z(s.U),
                qos_violation=z(s.U, dtype=torch.bool),
                safety_violation=z(s.M, dtype=torch.bool),
                sic_ok=torch.ones(N, s.F, dtype=torch.bool, device=dev),
                lam=s.lam.to(f32),
                t=s.t.clone(),
            )
        else:
            vals = dict(
                sum_rate=step.sum_rate.to(f32),
                rates=step.rates.to(f32),
                qos_violation=step.qos_violation,
                safety_violation=step.safety_violation,
                sic_ok=step.sic_ok,
                lam=step.lam.to(f32),
                t=step.t,
            )
        return TensorDict(vals, batch_size=[N], device=dev)

    # -- EnvBase ---------------------------------------------------------------------------------

    @torch.no_grad()
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None or bool(mask.all()):
            self.sim.reset(seed=self._next_seed)
            self._next_seed = None
        else:
            ids = torch.nonzero(mask.reshape(self.num_envs)).flatten().tolist()
            if ids:
                self.sim.reset(env_ids=ids)
        if self._frames is not None and (mask is None or bool(mask.reshape(-1)[0])):
            self._frames.reset()
        out = self._observe()
        out["info"] = self._info()
        false = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        out.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        return out

    @torch.no_grad()
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        flat = self._group_actions(tensordict)
        actions = {name: split_flat(g, flat[name]) for name, g in self.groups.items()}
        try:
            decoded = self.task.decode(actions)
        except ValueError as exc:  # outside the bounds or NaN: name the first such entry
            raise ValueError(self._out_of_bounds(flat) or str(exc)) from None
        step = self.sim.step(decoded)
        if self._frames is not None:
            self._frames.step(step)
        out = self._observe()
        rewards = self.task.rewards(step)  # own rewards where a group has them, else the team's
        for name in self.groups:
            out[name, "reward"] = rewards[name].to(torch.float32).unsqueeze(-1).clone()
        out["info"] = self._info(step)
        truncated = step.truncated.view(-1, 1)
        out.update(
            {"done": truncated.clone(), "terminated": torch.zeros_like(truncated), "truncated": truncated}
        )
        return out

    def render(self, mode: str = "rgb_array"):
        """Environment 0 seen from above, ``[512, 512, 3]`` uint8 numpy
        (:mod:`marl_aris.record.frame`), as BenchMARL's video logging calls it
        (``env.render(mode="rgb_array")``). The ARIS trails start at the first call's slot."""
        if mode != "rgb_array":
            raise ValueError(f"render: only mode='rgb_array' is drawn, got {mode!r}")
        if self._frames is None:
            from marl_aris.record.frame import FrameRenderer

            self._frames = FrameRenderer(self.sim)
        return self._frames.frame()

    def _group_actions(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        """Each group's ``(group, "action")`` ``[N, A, D]``, checked before any use: present,
        real floating point (not complex, bool or integer), of the spec's shape (one line
        naming the group otherwise, never a raw torch error)."""
        out = {}
        for name, g in self.groups.items():
            x = tensordict.get((name, "action"), None)
            if not isinstance(x, torch.Tensor):
                raise ValueError(f"agent group {name!r}: the tensordict has no ({name!r}, 'action') tensor")
            if not x.is_floating_point():
                raise ValueError(
                    f"agent group {name!r}: actions must be real floating-point numbers, got dtype {x.dtype}"
                )
            shape = (self.num_envs, g.num_agents, self._bounds[name][0].numel())
            if tuple(x.shape) != shape:
                raise ValueError(
                    f"agent group {name!r}: actions need shape {list(shape)}, got {list(x.shape)}"
                )
            out[name] = x
        return out

    def _out_of_bounds(self, flat: dict[str, torch.Tensor]) -> str | None:
        """The first action entry outside its bounds (or NaN), named by group, agent, env and
        entry with the value and the bounds; None if there is none."""
        for name, x in flat.items():
            low, high = self._bounds[name]
            bad = ~((x >= low) & (x <= high))
            if bool(bad.any()):
                n, a, j = (int(i) for i in torch.nonzero(bad)[0])
                return (
                    f"agent group {name!r}: {self.group_map[name][a]} (env {n}) action entry "
                    f"{j} is {float(x[n, a, j])!r}, outside its bounds [{float(low[j]):g}, "
                    f"{float(high[j]):g}]"
                )
        return None

    def _set_seed(self, seed: int | None) -> None:
        """Reseed the noise stream (and the layout stream with ``resample_layout``) at the next
        full reset; the episodes then start from ``seed`` as ``sim.reset(seed=seed)``."""
        if seed is not None:
            self._next_seed = int(seed)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.sim.close()
        super().close(raise_if_closed=raise_if_closed)


def torchrl_env(
    config: ConfigSource = None,
    overrides: dict | list[str] | None = None,
    num_envs: int = 1,
    device: torch.device | str = "cpu",
    seed: int | None = None,
) -> ArisTorchRLEnv:
    """The batched TorchRL env of ``config`` (see :class:`ArisTorchRLEnv`, same arguments)."""
    return ArisTorchRLEnv(config, overrides, num_envs=num_envs, device=device, seed=seed)
