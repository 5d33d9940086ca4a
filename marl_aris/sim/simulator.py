"""The batched simulator: N environments of one scenario, stepped together on one device.

It owns the state (UAV positions, slot counter, last lambdas and rates), draws each slot's
channels, applies the UAV moves with their safety constraints, the RIS phases and the NOMA power
split, and returns rates, the eq.-12 reward and the QoS / safety / SIC flags. Every adapter (the
PettingZoo and Gymnasium environments, the training vector env), every baseline and the recorder
run on it, so there is one implementation of the system model.

A slot, in order (paper Algorithm 1, lines 5-10):

1. each UAV moves (an illegal move, e.g. into a building at or above the flight altitude, is
   cancelled and flagged, xi_m = 1); with
   ``scenario.user_mobility`` every user moves too (:func:`~marl_aris.physics.mobility.move_users`);
2. the slot's channels are drawn at the new positions (i.i.d. fading, eqs. 1-2; with
   ``channel.blockage`` every RIS hop is first tested against the buildings, and a blocked one is
   Rayleigh with the NLoS excess loss, :mod:`marl_aris.physics.blockage`), and, with
   ``channel.csi_nmse_db``, their estimate (:mod:`marl_aris.physics.csi`);
3. the RIS phases are set (agent, random or CSI-aware co-phasing; optional quantisation);
4. rates (eqs. 5-9), reward (eq. 12), flags; the slot counter advances, truncation at T.

CSI-aware callables (co-phasing, the lambda search) see the slot's CSI, :meth:`SlotChannels.csi`:
the true channels with perfect CSI, their estimate otherwise; rates are always computed on the true
channels. The estimate and the user headings come from noise streams of their own (seeded from the
simulator's seed through their own spawn keys), so perfect CSI and standing users draw exactly
what they drew before these features existed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_aris.config.schema import Config
from marl_aris.device import torch_device
from marl_aris.physics.blockage import (
    NLOS_EXCESS_DB,
    boxes_from_buildings,
    pad_boxes,
    segments_blocked,
)
from marl_aris.physics.csi import (
    cascaded_channel,
    cascaded_power,
    estimate,
    nmse_linear,
    reflected_from_cascaded,
)
from marl_aris.physics.fading import rician_scale, ris_link_geometry, steering_vector
from marl_aris.physics.mobility import (
    HOVER,
    apply_moves,
    assign_targets,
    legal_moves,
    move_users,
    moves_toward,
    random_headings,
)
from marl_aris.physics.power import LambdaSearch
from marl_aris.physics.rates import cluster_weights, noma_rates, oma_rates
from marl_aris.physics.reward import reward as eq12_reward
from marl_aris.physics.reward import user_shares
from marl_aris.physics.ris import (
    NearPairs,
    add_near,
    cophase,
    cophase_cascaded,
    edge_cascaded,
    los_cophase,
    near_pairs,
    quantize_phase,
    reflected_channel,
    reflected_near,
    reflected_rate_blocks,
    reflection,
    wrap_phase,
)
from marl_aris.physics.units import db_to_linear, noise_power_dbm, transmit_snr
from marl_aris.scenario.build import build_layout
from marl_aris.scenario.city import CITIES, grid_count
from marl_aris.scenario.layout import Layout
from marl_aris.seeding import CSI_STREAM, USER_STREAM, env_seeds, layout_rng, stream_seed
from marl_aris.sim.action import Action, LamArg, LosResidual, PhaseArg
from marl_aris.sim.channels import SlotChannels
from marl_aris.sim.noise import NoiseStream


@dataclass
class StepOutput:
    """What one slot produced, for N environments (every field a fresh tensor).

    Attributes:
        rates: ``[N, U]`` bps/Hz, R_u of every user (centre users c0.., then edge users f0..).
        sum_rate: ``[N]`` bps/Hz, R_sum.
        reward: ``[N]``, eq. 12.
        qos_violation: ``[N, U]`` bool, zeta_u = 1{R_u <= R_u^min}.
        safety_violation: ``[N, M]`` bool, xi_m (move cancelled).
        sic_ok: ``[N, F]`` bool, gamma_ci->f >= gamma_f at every centre user of the cluster.
        uav_xy: ``[N, M, 2]`` metres, positions after the move.
        user_xy: ``[N, U, 2]`` metres, user positions of the slot (they move with
            ``scenario.user_mobility``).
        theta: ``[N, M, K]`` rad, phases applied (after quantisation).
        lam: ``[N, I]``, lambdas applied (0 for BSs outside every cluster).
        t: ``[N]`` long, slots elapsed in the episode after this one.
        truncated: ``[N]`` bool, the episode reached T slots.
        blocked_br: ``[N, I, M]`` bool, BS -> ARIS hops blocked by a building in this slot
            (:attr:`SlotChannels.blocked_br`; all False without ``channel.blockage``).
        blocked_ru: ``[N, M, U]`` bool, ARIS -> user hops blocked in this slot (likewise).
        channels: the slot's :class:`SlotChannels`.
    """

    rates: torch.Tensor
    sum_rate: torch.Tensor
    reward: torch.Tensor
    qos_violation: torch.Tensor
    safety_violation: torch.Tensor
    sic_ok: torch.Tensor
    uav_xy: torch.Tensor
    user_xy: torch.Tensor
    theta: torch.Tensor
    lam: torch.Tensor
    t: torch.Tensor
    truncated: torch.Tensor
    blocked_br: torch.Tensor
    blocked_ru: torch.Tensor
    channels: SlotChannels


RIS_CHUNK_BYTES = 2**21
"""bytes of the RIS sum's operands (``[n, I + U, M K]`` complex) per chunk of environments: 2 MiB,
about a core's L2 cache; at hex-16/4 the sum costs ~2x more per environment at N = 512 unchunked
than at N = 16-64 (measured on the 2-core development machine)"""


NEAR_GROUP = 8
"""users per group of :meth:`BatchedSimulator.locality`: one ``[Q, M K] x [M K, 8]`` product
per group; at I = 128, M K = 480, radius 2 inter-site distances, 8 users per group took 263 us
per environment against 349 us with 4 and 551 us for the full ``[I, M K] x [M K, F]`` product
(one thread, the development machine)"""
NEAR_MAX_FRACTION = 0.5
"""the grouped RIS sum of :meth:`BatchedSimulator.locality` is used only where its listed
(BS, user) pairs are at most this fraction of the dense block's (I x the users it covers),
else the dense product (the far links' gains are zeroed by the same mask either way): at
hex-64/16 with a radius of 2 inter-site distances the lists hold 0.64 of the pairs and the
grouped sum cost 0.18-0.20 CPU-s against 0.135 for the dense one over 80 env-slots (row copies
and a product of 2/3 the size); at I = 128 (0.35) 263 against 551 us per environment"""


def z_order(xy: np.ndarray) -> np.ndarray:
    """``[V]`` the order of the points ``xy`` ``[V, 2]`` along a Z-order (Morton) curve over their
    bounding box (16 bits per axis): consecutive points are mostly near one another."""
    lo, span = xy.min(0), np.ptp(xy, 0).clip(min=1e-9)
    q = ((xy - lo) / span * 65535).astype(np.uint64)
    code = np.zeros(len(xy), dtype=np.uint64)
    for bit in range(16):
        for axis in range(2):
            code |= ((q[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(2 * bit + axis)
    return np.argsort(code, kind="stable")


AUX_STREAMS = ("csi", "users")
"""names of the auxiliary streams in :meth:`BatchedSimulator.rng_state` (present only when the
config uses them: imperfect CSI, moving users)"""


ABS2_SPLIT_MIN = 4096
"""entries of a complex tensor from which :func:`_abs2` adds the two squared planes rather than
reducing over them (2 calls more, 4x faster on ``[8, 256, 384]``; below, the calls dominate)"""


def _abs2(z: torch.Tensor) -> torch.Tensor:
    """``|z|^2 = re^2 + im^2`` of a complex tensor: one square of the real view, then one add of
    its two planes from :data:`ABS2_SPLIT_MIN` entries (bit-identical to ``.square().sum(-1)``
    over the pair, which is about 4x slower there: a reduction over an inner dimension of 2;
    measured on ``[8, 256, 384]``, one thread)."""
    sq = torch.view_as_real(z).square()
    if z.numel() < ABS2_SPLIT_MIN:  # fewer calls (a small step is bound by its calls)
        return sq.sum(-1)
    return sq[..., 0] + sq[..., 1]


class BatchedSimulator:
    """N environments of the scenario ``cfg`` describes.

    Args:
        cfg: a checked :class:`~marl_aris.config.Config`.
        num_envs: N.
        device: torch device of every tensor.
        seed: seed of the noise stream (and of layout resampling).
        per_env_rng: one generator per environment, so that environment j equals a single
            environment seeded ``seed + j`` (slower; see :mod:`marl_aris.sim.noise`).
        prefetch: draw the next slot's noise on a worker thread (default: on for the CPU from
            :data:`~marl_aris.sim.noise.PREFETCH_MIN_ENVS` environments).
        layout: use this layout instead of building one from ``cfg.scenario``.
    """

    def __init__(
        self,
        cfg: Config,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        seed: int = 0,
        per_env_rng: bool = False,
        prefetch: bool | None = None,
        layout: Layout | None = None,
    ):
        self.cfg = cfg
        self.num_envs = N = int(num_envs)
        self.device = torch_device(device)
        self.cdtype = torch.complex64 if cfg.channel.dtype == "complex64" else torch.complex128
        self.dtype = torch.float32 if self.cdtype == torch.complex64 else torch.float64
        self.layout = layout if layout is not None else build_layout(cfg.scenario)
        lay = self.layout
        self.I, self.M, self.U = lay.num_cells, lay.num_uavs, lay.num_users
        self.F, self.O, self.K = lay.num_edge_users, lay.num_obstacles, cfg.scenario.ris_elements
        self.T = cfg.scenario.slots
        self.per_env_rng = per_env_rng
        self.moves_enabled = cfg.agents.trajectory == "learned"
        """whether the UAVs move (``agents.trajectory: learned``); else every move is hover"""
        self.phase_mode = cfg.agents.phase_mode
        """the phase rule (``agents.phase_mode``): ``learned`` (the action's phases), ``random``
        (uniform each slot), ``closed_form`` (CSI co-phasing) or ``los`` (line-of-sight
        co-phasing, :meth:`los_phases`)"""

        ch, sy = cfg.channel, cfg.system
        self.kappa = db_to_linear(ch.kappa_db)
        self.rho0 = db_to_linear(ch.rho0_db)
        self.noise_dbm = noise_power_dbm(ch.noise_psd_dbm_hz, ch.bandwidth_hz)
        self.rho = transmit_snr(ch.tx_power_dbm, self.noise_dbm)
        self.inv_rho = 1.0 / self.rho
        self.use_ris = sy.ris

        # cluster structure, shared by every environment
        dev = self.device
        self.membership = torch.as_tensor(lay.membership, device=dev)  # [F, I]
        self.clustered = self.membership.any(0)  # [I]
        s_max = max((len(c) for c in lay.clusters), default=1)
        members = np.zeros((self.F, s_max), dtype=np.int64)
        mask = np.zeros((self.F, s_max), dtype=bool)
        for f, c in enumerate(lay.clusters):
            members[f, : len(c)] = c
            mask[f, : len(c)] = True
        self.members = torch.as_tensor(members, device=dev)
        self.member_mask = torch.as_tensor(mask, device=dev)
        self.edge_user = torch.arange(self.I, self.U, device=dev)
        # served[i, u]: BS i serves user u (its centre user and the edge user of its cluster)
        self.served = torch.cat(
            [torch.eye(self.I, dtype=torch.bool, device=dev), self.membership.T.bool()], 1
        )  # [I, U]
        self.rate_min = torch.tensor(
            [sy.rate_min_center_bps_hz] * self.I + [sy.rate_min_edge_bps_hz] * self.F,
            dtype=self.dtype,
            device=dev,
        )
        self._weights = cluster_weights(self.membership, self.dtype)
        operand_bytes = (self.I + self.U) * self.M * self.K * self.cdtype.itemsize
        self._ris_chunk = max(RIS_CHUNK_BYTES // operand_bytes, 1)
        """environments per chunk of the RIS sum (:data:`RIS_CHUNK_BYTES`)"""
        self.lambda_search = LambdaSearch(
            self.membership,
            self.rate_min,
            cfg.baseline.lam_grid_step,
            self.inv_rho,
            sy.enforce_sic,
        )
        self._alpha_direct = torch.as_tensor(self._direct_exponents(), dtype=self.dtype, device=dev)
        blocked = np.zeros((self.I, self.U), dtype=bool)
        if ch.edge_direct_blocked:
            blocked[:, self.I :] = True
        self._direct_open = torch.as_tensor(~blocked, device=dev)

        # per-environment geometry [N, ...]
        self.bs_xy = torch.empty(N, self.I, 2, dtype=self.dtype, device=dev)
        self.user_xy = torch.empty(N, self.U, 2, dtype=self.dtype, device=dev)
        self.user_home_xy = torch.empty(N, self.U, 2, dtype=self.dtype, device=dev)
        """``[N, U, 2]`` the layout's user positions (every episode starts there)"""
        self.obstacles_xy = torch.empty(N, self.O, 2, dtype=self.dtype, device=dev)
        self.B = self._building_capacity()
        self.boxes = torch.empty(N, self.B, 6, dtype=self.dtype, device=dev)
        """``[N, B, 6]`` every building as a box (x0, y0, 0, x1, y1, height), metres, tallest
        first, padded with zero-volume boxes (:func:`~marl_aris.physics.blockage.pad_boxes`)"""
        self._z_low_bs = min(cfg.scenario.bs_height_m, cfg.scenario.uav_height_m)
        self._B_above_bs = 0
        self.no_fly = torch.empty(N, self.B, 6, dtype=self.dtype, device=dev)
        """``[N, B, 6]`` the buildings at or above the UAV altitude H_R (the others padding):
        their footprints plus d_min forbid flight (:func:`~marl_aris.physics.mobility.apply_moves`)"""
        self.uav_start_xy = torch.empty(N, self.M, 2, dtype=self.dtype, device=dev)
        self.edge_of_uav = torch.empty(N, self.M, dtype=torch.long, device=dev)
        """``[N, M]`` long: the edge user (index among the F) assigned to each UAV, one-to-one,
        greedily by distance from the UAV starts to the users' start positions
        (:func:`~marl_aris.physics.mobility.assign_targets`; -1 for a UAV left without one,
        M > F); set with the layout"""
        self._direct_scale = torch.empty(N, self.I, self.U, dtype=self.dtype, device=dev)
        # far ends of the two hops of every ARIS, BSs then users [N, I + U, 2], and the squared
        # height differences ARIS - BS, ARIS - user [I + U] (users at 0 m)
        self._far_xy = torch.empty(N, self.I + self.U, 2, dtype=self.dtype, device=dev)
        sc = cfg.scenario
        dz_far = [sc.uav_height_m - sc.bs_height_m] * self.I + [sc.uav_height_m] * self.U
        self._far_dz2 = torch.tensor(dz_far, dtype=self.dtype, device=dev).square()
        self._hop_cache: tuple[torch.Tensor, ...] | None = None
        """the last slot's ARIS positions and their :meth:`hop_links` (cleared when the far ends
        move)"""
        # heights of the two ends of every hop, for the blockage test: ARIS, then BSs and users
        self.blockage = ch.blockage and self.use_ris
        self._far_z = torch.tensor([sc.bs_height_m] * self.I + [0.0] * self.U, dtype=self.dtype, device=dev)
        eta_db = ch.nlos_excess_db if ch.nlos_excess_db is not None else NLOS_EXCESS_DB.get(sc.city, 0.0)
        self.nlos_loss = db_to_linear(-eta_db)
        """eta_NLoS as a linear power factor <= 1 (``channel.nlos_excess_db`` or the city's)"""
        self.env_layouts: list[Layout] = [lay] * N
        """the layout of every environment (with ``resample_layout`` redrawn at each reset; for
        planners that need one environment's city, e.g. ``los_map``)"""
        self.radius_m = sy.interference_radius_m
        """``system.interference_radius_m`` (None: the exact model)"""
        self._locality_cache: tuple[torch.Tensor, NearPairs] | None = None
        """:meth:`locality` at the current positions (None: to be recomputed)"""
        self._user_order = torch.as_tensor(z_order(lay.user_xy), device=dev)
        """``[U]`` long, the users along a Z-order curve of the layout's positions (nearby
        users next to one another: the groups of :meth:`locality`)"""
        self._write_layout(lay, slice(None))

        # state
        self.uav_xy = self.uav_start_xy.clone()
        self.t = torch.zeros(N, dtype=torch.long, device=dev)
        self.lam = torch.zeros(N, self.I, dtype=self.dtype, device=dev)
        self.rates = torch.zeros(N, self.U, dtype=self.dtype, device=dev)

        width = self.I * self.U + (self.I * self.M * self.K + self.M * self.U * self.K) * self.use_ris
        uniform = self.M * self.K if self.phase_mode == "random" else 0
        self.noise = NoiseStream(N, width, uniform, self.cdtype, self.device, per_env_rng, prefetch)
        # imperfect CSI: the estimation errors of the direct and cascaded links, a stream of
        # their own (so the channel draws are those of perfect CSI)
        self.csi_e = None if ch.csi_nmse_db is None else nmse_linear(ch.csi_nmse_db)
        self.csi_noise = None
        if self.csi_e is not None:
            csi_width = self.I * self.U + self.M * self.I * self.U * self.K * self.use_ris
            self.csi_noise = NoiseStream(N, csi_width, 0, self.cdtype, self.device, per_env_rng, prefetch)
        # moving users: one heading per user per slot, a stream of its own
        self.mobile = sc.user_mobility != "none"
        self.user_step_m = sc.user_speed_mps * sc.slot_duration_s
        self.user_noise = None
        if self.mobile:
            self.user_noise = NoiseStream(N, self.U, 0, self.cdtype, self.device, per_env_rng, prefetch=False)
        self._layout_rngs: list[np.random.Generator | None] = [None] * (N if per_env_rng else 1)
        self._violated = torch.zeros(N, self.M, dtype=torch.bool, device=dev)
        self.reset(seed=seed)

    # ---------------------------------------------------------------------------------------
    # geometry
    # ---------------------------------------------------------------------------------------

    def _direct_exponents(self) -> np.ndarray:
        """``[I, U]`` path-loss exponents of the direct links (paper Sec. IV-A)."""
        ch = self.cfg.channel
        alpha = np.full((self.I, self.U), ch.alpha_interference)
        alpha[np.arange(self.I), np.arange(self.I)] = ch.alpha_direct
        alpha[:, self.I :] = ch.alpha_edge_direct
        return alpha

    def _building_capacity(self) -> int:
        """B, the padded number of buildings per environment: the layout's, or with
        ``resample_layout`` the most a city of its environment can hold over the area."""
        sc = self.cfg.scenario
        count = self.layout.num_buildings
        if sc.resample_layout and sc.buildings is None and sc.city != "none":
            count = max(count, grid_count(CITIES[sc.city], self.layout.area_m))
        return count

    def _write_layout(self, lay: Layout, rows) -> None:
        """Copy a layout's positions into environment rows ``rows`` and refresh direct gains."""
        as_t = lambda a: torch.as_tensor(a, dtype=self.dtype, device=self.device)  # noqa: E731
        if lay.num_buildings > self.B:
            raise ValueError(
                f"a layout with {lay.num_buildings} buildings exceeds the simulator's capacity B = {self.B}"
            )
        boxes = boxes_from_buildings(as_t(lay.buildings))
        boxes = boxes[boxes[:, 5].argsort(descending=True)]  # tallest first
        tall = boxes[:, 5] >= lay.uav_height_m
        self.boxes[rows] = pad_boxes(boxes, self.B)
        self.no_fly[rows] = pad_boxes(boxes[tall], self.B)
        # a building no taller than both ends of a BS -> ARIS hop cannot block it
        self._B_above_bs = int((self.boxes[..., 5] > self._z_low_bs).sum(1).max()) if self.B else 0
        self.bs_xy[rows] = as_t(lay.bs_xy)
        self.user_home_xy[rows] = as_t(lay.user_xy)
        self.user_xy[rows] = self.user_home_xy[rows]
        self.obstacles_xy[rows] = as_t(lay.obstacles_xy).reshape(self.O, 2)
        self.uav_start_xy[rows] = as_t(lay.uav_start_xy)
        self.edge_of_uav[rows] = assign_targets(self.uav_start_xy[rows], self.user_home_xy[rows][:, self.I :])
        self._user_geometry(rows)

    def _user_geometry(self, rows) -> None:
        """Refresh the direct-link scales and the ARIS far ends of rows ``rows`` from the user
        positions (once per layout; every slot with moving users)."""
        dz = self.layout.bs_height_m  # users at height 0
        d = (
            (self.bs_xy[rows].unsqueeze(2) - self.user_xy[rows].unsqueeze(1)).square().sum(-1) + dz**2
        ).sqrt()
        scale = (self.rho0 * d.pow(-self._alpha_direct)).sqrt() * self._direct_open
        self._direct_scale[rows] = scale
        self._far_xy[rows] = torch.cat([self.bs_xy[rows], self.user_xy[rows]], -2)
        self._locality_cache = None
        self._hop_cache = None

    def place_users(self, user_xy: torch.Tensor) -> None:
        """Put the users at ``user_xy [N, U, 2]`` metres and refresh the channel geometry (for
        planners that evaluate the users' current positions, e.g. exhaustive search with moving
        users)."""
        self.user_xy = user_xy.to(self.dtype).clone()
        self._user_geometry(slice(None))

    # ---------------------------------------------------------------------------------------
    # reset
    # ---------------------------------------------------------------------------------------

    def reset(self, seed: int | Sequence[int] | None = None, env_ids: Sequence[int] | None = None):
        """Start new episodes in ``env_ids`` (all when None).

        Args:
            seed: reseed the noise stream (an int for the batch; with ``per_env_rng`` an int gives
                env j the seed ``seed + j``, a sequence one seed per env in ``env_ids``).
            env_ids: environments to reset.
        """
        ids = list(range(self.num_envs)) if env_ids is None else [int(j) for j in env_ids]
        resample = self.cfg.scenario.resample_layout
        if seed is not None:
            self.noise.seed(seed, None if env_ids is None else ids)
            for stream, key in ((self.csi_noise, CSI_STREAM), (self.user_noise, USER_STREAM)):
                if stream is not None:
                    self._seed_aux(stream, key, seed, ids, env_ids is None)
            if resample:
                base = self.cfg.scenario.layout_seed
                if self.per_env_rng:
                    for j, s in zip(ids, env_seeds(seed, ids)):
                        self._layout_rngs[j] = layout_rng(s, base)
                else:
                    self._layout_rngs[0] = layout_rng(seed, base)
        if resample:
            for j in ids:
                rng = self._layout_rngs[j if self.per_env_rng else 0]
                self.env_layouts[j] = build_layout(self.cfg.scenario, rng)
                self._write_layout(self.env_layouts[j], [j])  # keep the env dim
        rows = (torch.as_tensor(ids, device=self.device),)
        # out of place: the tensors handed out in earlier StepOutputs keep their values
        zero = torch.zeros((), dtype=self.dtype, device=self.device)
        self.uav_xy = self.uav_xy.index_put(rows, self.uav_start_xy[rows])
        self.t = self.t.index_put(rows, torch.zeros((), dtype=torch.long, device=self.device))
        init = self.cfg.system.initial_lam * self.clustered.to(self.dtype)
        self.lam = self.lam.index_put(rows, init)
        self.rates = self.rates.index_put(rows, zero)
        self._violated = self._violated.index_put(rows, torch.zeros((), dtype=torch.bool, device=self.device))
        if self.mobile:  # every episode starts from the layout's user positions
            self.user_xy = self.user_xy.index_put(rows, self.user_home_xy[rows])
            self._user_geometry(rows)

    def _seed_aux(self, stream: NoiseStream, key: int, seed, ids: list[int], everyone: bool) -> None:
        """Seed an auxiliary stream (CSI errors, user headings) from the reset's seed through its
        own spawn key: env j of a per-env batch draws what a single env seeded ``seed + j`` does."""
        if self.per_env_rng:
            stream.seed([stream_seed(s, key) for s in env_seeds(seed, ids)], None if everyone else ids)
        else:
            stream.seed(stream_seed(seed, key))

    # ---------------------------------------------------------------------------------------
    # step
    # ---------------------------------------------------------------------------------------

    def step(self, action: Action) -> StepOutput:
        """Advance every environment by one slot.

        Args:
            action: the slot's :class:`~marl_aris.sim.action.Action`: ``move [N, M]`` long,
                move index per UAV (0 left, 1 right, 2 down, 3 up, 4 hover; ignored with
                ``trajectory: hover``); ``theta [N, M, K]`` float phases in radians, in
                [-pi, pi) (used as given: the reflection is 2 pi-periodic; the adapters wrap
                user input), residuals on line-of-sight co-phasing
                (:class:`~marl_aris.sim.action.LosResidual`), or a function of the slot's
                :class:`SlotChannels` returning them (CSI-aware policies, e.g. :meth:`cophase`;
                ignored with ``phase_mode`` random, closed_form or los); ``lam [N, I]`` float lambdas
                in (0.5, 1) (entries of unclustered BSs are ignored), or a function
                ``(gain, gain_int) -> lam`` of the slot's channel gains (e.g.
                :attr:`lambda_search`), or None (the last lambdas).
        """
        channels = self.advance(action.move)
        return self.finish(channels, action.theta, action.lam)

    def advance(self, move: torch.Tensor) -> SlotChannels:
        """Steps 1-2 of a slot: move the UAVs and draw the slot's channels (the CSI)."""
        sc = self.cfg.scenario
        if not self.moves_enabled:  # trajectory: hover
            move = torch.full_like(move, HOVER)
        if self.mobile:
            heading = random_headings(self.user_noise.next()[0])
            self.user_xy = move_users(
                self.user_xy,
                heading,
                self.user_step_m,
                self.bs_xy,
                self.user_home_xy,
                sc.cell_radius_m,
                self.half_area_m,
                self.boxes,
            )
            self._user_geometry(slice(None))
        self.uav_xy, self._violated = apply_moves(
            self.uav_xy,
            move,
            sc.step_m,
            self.layout.area_m / 2.0,
            self.obstacles_xy,
            sc.forbidden_radius_m,
            sc.uav_separation_m,
            self.no_fly,
        )
        return self.draw_channels(self.uav_xy)

    def hop_links(self, uav_xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Geometry of both hops of every ARIS at ``uav_xy [N, M, 2]``, far ends BSs then users:
        ``sin_w``, ``d`` ``[N, M, I + U]`` (:func:`~marl_aris.physics.fading.ris_link_geometry`)
        and the steering vectors ``a(w)`` ``[N, M, I + U, K]`` complex (eq. 2's line-of-sight
        part). While neither the ARIS nor the far ends move (hovering UAVs and static users: the
        LOS lambda search, ``los``, ``trajectory: hover``) the last slot's are returned, the same
        numbers; callers only read them."""
        cached = self._hop_cache
        if cached is not None and torch.equal(cached[0], uav_xy):
            return cached[1], cached[2], cached[3]
        self._hop_cache = None  # release the old vectors before the new ones are built
        sin_w, d = ris_link_geometry(uav_xy, self._far_xy, self._far_dz2)
        a = steering_vector(sin_w, self.K)
        self._hop_cache = (uav_xy.clone(), sin_w, d, a)
        return sin_w, d, a

    def draw_channels(self, uav_xy: torch.Tensor, normal: torch.Tensor | None = None) -> SlotChannels:
        """One slot's channels with the ARIS at ``uav_xy`` ``[N, M, 2]``.

        Args:
            uav_xy: ``[N, M, 2]`` ARIS positions in metres.
            normal: ``[N, width]`` complex standard normals to build the fading from (consumed
                in place); default: the next block of the noise stream. Passing the same draws
                for different positions gives common random numbers (used by exhaustive search).
        """
        N, I, M, U, K = self.num_envs, self.I, self.M, self.U, self.K
        if normal is None:
            normal, uniform = self.noise.next()
        else:
            uniform = None
        h_direct = normal.narrow(1, 0, I * U).view(N, I, U) * self._direct_scale
        if not self.use_ris:
            return self._with_estimate(SlotChannels(uav_xy, h_direct, None, None, None, None))
        sin_w, d, a = self.hop_links(uav_xy)
        # g <- sqrt(kappa) a(w) + g (eq. 2, as rician_normalized_), sin w = dx / d_3D
        g_br = normal.narrow(1, I * U, I * M * K).view(N, I, M, K)
        g_ru = normal.narrow(1, I * U + I * M * K, M * U * K).view(N, M, U, K)
        blocked = self.blocked_hops(uav_xy) if self.blockage else None  # [N, M, I + U]
        if blocked is None:
            g_br.add_(a.narrow(2, 0, I).transpose(1, 2), alpha=math.sqrt(self.kappa))
            g_ru.add_(a.narrow(2, I, U), alpha=math.sqrt(self.kappa))
        else:  # a blocked hop has no line-of-sight part (Rician -> Rayleigh)
            coef = ((~blocked) * math.sqrt(self.kappa)).to(g_br.dtype).unsqueeze(-1)
            g_br.addcmul_(a.narrow(2, 0, I).transpose(1, 2), coef.narrow(2, 0, I).transpose(1, 2))
            g_ru.addcmul_(a.narrow(2, I, U), coef.narrow(2, I, U))
        d_br = d.narrow(2, 0, I).transpose(1, 2).contiguous()  # [N, I, M]
        d_ru = d.narrow(2, I, U).contiguous()  # [N, M, U]
        alpha = self.cfg.channel.alpha_ris
        phase = None if uniform is None else uniform.view(N, M, K)
        if blocked is None:
            scale_br = rician_scale(self.rho0 * d_br.pow(-alpha), self.kappa)
            scale_ru = rician_scale(self.rho0 * d_ru.pow(-alpha), self.kappa)
            return self._with_estimate(
                SlotChannels(
                    uav_xy, h_direct, g_br, scale_br, g_ru, scale_ru, phase, link_geometry=(sin_w, d)
                )
            )
        # a blocked hop: Rayleigh of mean gain eta_NLoS rho0 d^-alpha (scale without 1 + kappa)
        blocked_br = blocked.narrow(2, 0, I).transpose(1, 2)  # [N, I, M]
        blocked_ru = blocked.narrow(2, I, U)  # [N, M, U]
        scale_br = self._hop_scale(d_br, blocked_br)
        scale_ru = self._hop_scale(d_ru, blocked_ru)
        return self._with_estimate(
            SlotChannels(
                uav_xy,
                h_direct,
                g_br,
                scale_br,
                g_ru,
                scale_ru,
                phase,
                link_geometry=(sin_w, d),
                blocked_br=blocked_br,
                blocked_ru=blocked_ru,
            )
        )

    def _hop_scale(self, d: torch.Tensor, blocked: torch.Tensor) -> torch.Tensor:
        """Scales of RIS hops of length ``d`` metres: eq. 2's ``sqrt(rho0 d^-alpha / (1 +
        kappa))`` in line of sight, ``sqrt(eta_NLoS rho0 d^-alpha)`` where ``blocked``
        (:mod:`marl_aris.physics.blockage`)."""
        gain = self.rho0 * d.pow(-self.cfg.channel.alpha_ris)
        factor = torch.where(blocked, self.nlos_loss, 1.0 / (1.0 + self.kappa))
        return (gain * factor).sqrt()

    def blocked_hops(self, uav_xy: torch.Tensor) -> torch.Tensor:
        """``[N, M, I + U]`` bool: which straight paths from every ARIS at ``uav_xy [N, M, 2]``
        (altitude H_R) to every BS (at H_B) and then every user (at 0 m) pass through a building
        (:func:`~marl_aris.physics.blockage.segments_blocked`, the users' current positions)."""
        N, M = uav_xy.shape[:2]
        E = self._far_xy.shape[1]
        ris = torch.cat([uav_xy, uav_xy.new_full((N, M, 1), self.cfg.scenario.uav_height_m)], -1)
        far = torch.cat([self._far_xy, self._far_z.expand(N, E).unsqueeze(-1)], -1)  # [N, E, 3]

        def test(ends: slice, boxes: torch.Tensor) -> torch.Tensor:
            n = ends.stop - ends.start
            p0 = ris.unsqueeze(2).expand(N, M, n, 3).reshape(N, M * n, 3)
            p1 = far[:, ends].unsqueeze(1).expand(N, M, n, 3).reshape(N, M * n, 3)
            return segments_blocked(p0, p1, boxes).view(N, M, n)

        # BS hops only against the buildings taller than their lower end (boxes tallest first)
        return torch.cat(
            [test(slice(0, self.I), self.boxes[:, : self._B_above_bs]), test(slice(self.I, E), self.boxes)],
            -1,
        )

    def _with_estimate(self, channels: SlotChannels) -> SlotChannels:
        """``channels`` with their estimate attached (imperfect CSI only)."""
        if self.csi_noise is not None:
            channels.estimate = self.estimate(channels)
        return channels

    def estimate(self, channels: SlotChannels) -> SlotChannels:
        """The slot's channel estimate with NMSE ``channel.csi_nmse_db``
        (:func:`~marl_aris.physics.csi.estimate` of the direct links and of the cascaded
        channels, :func:`~marl_aris.physics.csi.cascaded_channel`), from the CSI noise stream."""
        N, I, M, U, K = self.num_envs, self.I, self.M, self.U, self.K
        w = self.csi_noise.next()[0]
        e = self.csi_e
        h_direct = estimate(
            channels.h_direct, self._direct_scale.square(), e, w.narrow(1, 0, I * U).view(N, I, U)
        )
        if not self.use_ris:
            return SlotChannels(channels.uav_xy, h_direct, None, None, None, None, channels.uniform_phase)
        c = cascaded_channel(channels.g_br, channels.scale_br, channels.g_ru, channels.scale_ru)
        if channels.blocked_br is None:
            power = cascaded_power(channels.scale_br, channels.scale_ru, self.kappa)
        else:  # a blocked hop has no line-of-sight part: kappa = 0 there
            power = cascaded_power(
                channels.scale_br,
                channels.scale_ru,
                self.kappa * (~channels.blocked_br),
                self.kappa * (~channels.blocked_ru),
            )
        c_hat = estimate(c, power, e, w.narrow(1, I * U, M * I * U * K).view(N, M, I, U, K))
        return SlotChannels(
            channels.uav_xy,
            h_direct,
            None,
            None,
            None,
            None,
            channels.uniform_phase,
            cascaded=c_hat,
            link_geometry=channels.link_geometry,
            blocked_br=channels.blocked_br,
            blocked_ru=channels.blocked_ru,
        )

    def gains(self, channels: SlotChannels, theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Effective gains ``|H|^2`` and interference gains ``|G|^2``, both ``[N, I, U]``.

        ``H_iu = h_iu + sum_m h_mu^T Theta_m h_im`` (eq. 4); G = h (direct links only, as in the
        paper) or G = H with ``interference_via_ris``. With G = h the rates read H only from each
        centre user's own BS and at the edge users, so only those blocks get the reflected part
        (:func:`~marl_aris.physics.ris.reflected_rate_blocks`): the other entries of the centre
        users' columns of ``|H|^2`` are the direct gains there (equal to ``|G|^2``). With
        ``system.interference_radius_m`` the links of :meth:`beyond_radius` are 0 in both, and
        the reflected part is computed only for the Q BSs within the radius of each user
        (:meth:`locality`, :func:`~marl_aris.physics.ris.reflected_near`): the RIS sum costs
        O(U Q M K) per environment instead of O(I U M K), where the lists are short enough to
        pay (:data:`NEAR_MAX_FRACTION`; else the dense sum, then the same mask).
        """
        h = channels.h_direct
        via_ris = self.cfg.system.interference_via_ris
        local = self.locality() if self.radius_m is not None else None
        if self.use_ris and channels.cascaded is not None:  # an estimate
            H = h + reflected_from_cascaded(channels.cascaded, reflection(theta))
        elif self.use_ris:
            H = h.clone()
            s = reflection(theta)
            step = self._ris_chunk
            parts = (channels.g_br, channels.scale_br, channels.g_ru, channels.scale_ru, s)
            for a in range(0, self.num_envs, step):  # chunks of envs whose operands stay in cache
                n = min(step, self.num_envs - a)
                if n == self.num_envs:  # one chunk: no views (a small step is bound by its calls)
                    hops, Hc = list(parts), H
                else:
                    hops, Hc = [x.narrow(0, a, n) for x in parts], H.narrow(0, a, n)
                near = None if local is None else local[1]
                if via_ris and near is None:
                    Hc.add_(reflected_channel(*hops))
                elif via_ris:  # each user's BSs within the radius only
                    add_near(Hc, reflected_near(*hops, near), near)
                else:  # only the blocks the rates read (see the docstring)
                    own, edge = reflected_rate_blocks(*hops, near)
                    if near is None:
                        Hc.narrow(2, self.I, self.F).add_(edge)
                    else:
                        add_near(Hc, edge, near)
                    Hc.narrow(2, 0, self.I).diagonal(dim1=1, dim2=2).add_(own)
        else:
            H = h
        gain = _abs2(H)
        gain_int = gain if via_ris else _abs2(h)
        if local is not None:  # opt-in locality: far BSs do not interfere
            far = local[0]
            gain = gain.masked_fill(far, 0.0)
            gain_int = gain if via_ris else gain_int.masked_fill(far, 0.0)
        return gain, gain_int

    def beyond_radius(self, radius_m: float) -> torch.Tensor:
        """``[N, I, U]`` bool: BS i is farther than ``radius_m`` (horizontal metres) from user u
        at the current positions and does not serve it (:attr:`served`): the links
        ``system.interference_radius_m`` drops."""
        d2 = (self.bs_xy.unsqueeze(2) - self.user_xy.unsqueeze(1)).square().sum(-1)
        return (d2 > radius_m * radius_m) & ~self.served

    def locality(self) -> tuple[torch.Tensor, NearPairs | None]:
        """The links ``system.interference_radius_m`` keeps, at the current positions
        (recomputed when the users or the layout move, else cached).

        Returns:
            ``far`` ``[N, I, U]`` bool (:meth:`beyond_radius`), and the :class:`NearPairs` of
            the other links whose reflected part the rates read: of every user with
            ``interference_via_ris``, else of the edge users (the centre users read only their
            own BS's, :func:`~marl_aris.physics.ris.reflected_rate_blocks`), in groups of
            :data:`NEAR_GROUP` users along :attr:`_user_order`. A group's BS list holds every
            BS near one of its users; the far links it also lists get their gain zeroed with
            ``far``. None where the lists would hold more than :data:`NEAR_MAX_FRACTION` of
            the dense block's pairs (small layouts, where the radius leaves most BSs in): the
            dense product is cheaper there.
        """
        if self._locality_cache is None:
            far = self.beyond_radius(self.radius_m)
            users = self._user_order
            if not self.cfg.system.interference_via_ris:
                users = users[users >= self.I]
            near: NearPairs | None = near_pairs(~far, users, NEAR_GROUP)
            listed = near.bss.numel() * near.users.shape[1]
            if listed > NEAR_MAX_FRACTION * self.I * users.numel():
                near = None
            self._locality_cache = (far, near)
        return self._locality_cache

    def phases(self, channels: SlotChannels, theta: PhaseArg) -> torch.Tensor:
        """Step 3: the phases of the slot, ``[N, M, K]``, after ``phase_mode`` and quantisation."""
        mode = self.phase_mode
        if mode == "random":
            theta = channels.uniform_phase
        elif mode == "closed_form":
            theta = self.cophase(channels.csi(), self.cfg.system.cophase_targets)
        elif mode == "los":
            theta = self.los_phases(channels.uav_xy, channels.link_geometry, self.cfg.system.cophase_targets)
        elif isinstance(theta, LosResidual):
            theta = wrap_phase(
                self.los_phases(channels.uav_xy, channels.link_geometry, self.cfg.system.cophase_targets)
                + theta.residual
            )
        elif callable(theta):
            theta = theta(channels.csi())
        elif theta is None:
            if self.use_ris:
                raise ValueError("phase_mode 'learned' needs phases: pass theta [N, M, K]")
            theta = torch.zeros(self.num_envs, self.M, self.K, dtype=self.dtype, device=self.device)
        if theta.dtype != self.dtype:
            theta = theta.to(self.dtype)
        bits = self.cfg.channel.phase_bits
        return theta if bits is None else quantize_phase(theta, bits)

    def finish(self, channels: SlotChannels, theta: PhaseArg, lam: LamArg | None) -> StepOutput:
        """Steps 3-4 of a slot: phases, rates, reward and flags; advances the slot counter.

        A callable ``theta`` or ``lam`` sees the slot's CSI (:meth:`SlotChannels.csi`): with
        imperfect CSI the lambda search runs on the estimated gains, the rates on the true ones.
        """
        theta = self.phases(channels, theta)
        gain, gain_int = self.gains(channels, theta)
        if callable(lam):
            lam = (
                lam(*self.gains(channels.estimate, theta))
                if channels.estimate is not None
                else lam(gain, gain_int)
            )
        elif lam is None:
            lam = self.lam
        if lam.dtype != self.dtype:
            lam = lam.to(self.dtype)
        lam = lam * self.clustered
        sy = self.cfg.system
        if sy.access == "noma":
            rates, sic_ok = noma_rates(
                gain, gain_int, lam, self.membership, self.inv_rho, sy.enforce_sic, self._weights
            )
        else:
            rates = oma_rates(gain, gain_int, self.membership, self.inv_rho)
            sic_ok = torch.ones(self.num_envs, self.F, dtype=torch.bool, device=self.device)
        r, zeta = eq12_reward(rates, self.rate_min, self._violated, sy.k_viol)
        self.t = self.t + 1
        self.lam = lam
        self.rates = rates
        return StepOutput(
            rates=rates,
            sum_rate=rates.sum(-1),
            reward=r,
            qos_violation=zeta,
            safety_violation=self._violated,
            sic_ok=sic_ok,
            uav_xy=self.uav_xy,
            user_xy=self.user_xy,
            theta=theta,
            lam=lam,
            t=self.t,
            truncated=self.t >= self.T,
            channels=channels,
            **self._blocked_masks(channels),
        )

    def _blocked_masks(self, channels: SlotChannels) -> dict[str, torch.Tensor]:
        """The slot's ``blocked_br`` / ``blocked_ru`` for :class:`StepOutput` (fresh all-False
        tensors where nothing was tested)."""
        if channels.blocked_br is not None:
            return {"blocked_br": channels.blocked_br, "blocked_ru": channels.blocked_ru}
        N, dev = self.num_envs, self.device
        return {
            "blocked_br": torch.zeros(N, self.I, self.M, dtype=torch.bool, device=dev),
            "blocked_ru": torch.zeros(N, self.M, self.U, dtype=torch.bool, device=dev),
        }

    # ---------------------------------------------------------------------------------------
    # CSI-aware helpers (closed-form phases, nearest edge user)
    # ---------------------------------------------------------------------------------------

    def bs_rewards(self, out: StepOutput) -> torch.Tensor:
        """``[N, I]``: each BS's part of the slot's reward, the eq.-12 shares
        (:func:`~marl_aris.physics.reward.user_shares`) of the users it serves (``served``,
        its centre user and its cluster's edge user; 0 at a BS outside every cluster, whose
        centre user counts alone), the credit of its lambda (``agents.power_credit: served``)."""
        shares = user_shares(out.rates, out.qos_violation)  # [N, U]
        return shares @ self.served.to(shares.dtype).T

    def _edge_distance2(self, uav_xy: torch.Tensor) -> torch.Tensor:
        """``[N, M, F]`` m^2: squared horizontal distance of every ARIS to every edge user."""
        edge_xy = self.user_xy[:, self.I :]  # [N, F, 2]
        return (uav_xy.unsqueeze(2) - edge_xy.unsqueeze(1)).square().sum(-1)

    def target_cluster(self, uav_xy: torch.Tensor) -> torch.Tensor:
        """``[N, M]`` long: the cluster whose edge user is nearest each ARIS (its co-phasing
        target)."""
        return self._edge_distance2(uav_xy).argmin(-1)

    def target_clusters(self, uav_xy: torch.Tensor, targets: int) -> torch.Tensor:
        """``[N, M, J]`` long: the J = min(``targets``, F) clusters whose edge users are nearest
        each ARIS, nearest first (its co-phasing targets, :meth:`los_phases`)."""
        return self._edge_distance2(uav_xy).topk(min(targets, self.F), -1, largest=False).indices

    def phase_targets(self, uav_xy: torch.Tensor, targets: int) -> torch.Tensor:
        """The co-phasing targets of :meth:`cophase` and :meth:`los_phases`: the nearest
        cluster ``[N, M]`` (:meth:`target_cluster`) for ``targets`` = 1, else the J nearest
        ``[N, M, J]`` (:meth:`target_clusters`), whose co-phasings are superposed."""
        return self.target_cluster(uav_xy) if targets == 1 else self.target_clusters(uav_xy, targets)

    def edge_targets(self) -> torch.Tensor:
        """``[N, M, 2]`` metres: the current position of the edge user each UAV is assigned to
        (:attr:`edge_of_uav`); a UAV left without one (M > F) gets its own position (it
        hovers)."""
        f = self.edge_of_uav
        edge_xy = self.user_xy[:, self.I :]
        picked = edge_xy.gather(1, f.clamp_min(0).unsqueeze(-1).expand(-1, -1, 2))
        return torch.where((f >= 0).unsqueeze(-1), picked, self.uav_xy)

    def legal_moves(self) -> torch.Tensor:
        """``[N, M, 5]`` bool: the moves of every UAV that would not be cancelled
        (:func:`~marl_aris.physics.mobility.legal_moves`, against the other UAVs' current
        positions)."""
        sc = self.cfg.scenario
        return legal_moves(
            self.uav_xy,
            sc.step_m,
            self.half_area_m,
            self.obstacles_xy,
            sc.forbidden_radius_m,
            sc.uav_separation_m,
            self.no_fly,
        )[0]

    def moves_toward(self, target_xy: torch.Tensor) -> torch.Tensor:
        """``[N, M]`` long: every UAV's greedy legal unit move toward ``target_xy [N, M, 2]``
        metres (:func:`~marl_aris.physics.mobility.moves_toward`; hover when none comes
        nearer)."""
        sc = self.cfg.scenario
        return moves_toward(
            self.uav_xy,
            target_xy,
            sc.step_m,
            self.half_area_m,
            self.obstacles_xy,
            sc.forbidden_radius_m,
            sc.uav_separation_m,
            self.no_fly,
        )

    def cophase(self, channels: SlotChannels, targets: int = 1) -> torch.Tensor:
        """CSI-aware co-phasing of every ARIS toward its nearest edge user's cluster
        (:func:`~marl_aris.physics.ris.cophase`; on the cascaded channels of an estimate,
        :func:`~marl_aris.physics.ris.cophase_cascaded`), ``[N, M, K]``; with ``targets`` J > 1
        the superposed co-phasing toward its J nearest edge users' clusters
        (:meth:`target_clusters`)."""
        if not self.use_ris or self.F == 0:
            return torch.zeros(self.num_envs, self.M, self.K, dtype=self.dtype, device=self.device)
        target = self.phase_targets(channels.uav_xy, targets)
        if channels.cascaded is not None:
            return cophase_cascaded(
                edge_cascaded(channels.cascaded, self.members, self.edge_user), self.member_mask, target
            )
        return cophase(
            channels.g_br,
            channels.scale_br,
            channels.g_ru,
            channels.scale_ru,
            self.members,
            self.member_mask,
            self.edge_user,
            target,
        )

    def open_targets(
        self, uav_xy: torch.Tensor, targets: int, blocked_br: torch.Tensor, blocked_ru: torch.Tensor
    ) -> torch.Tensor:
        """The co-phasing targets of :meth:`los_phases` in a city: the J = min(``targets``, F)
        nearest edge users of each ARIS that it reaches by at least one clear cascaded path
        (its hop to the edge user and the hop from one of the cluster's BSs both unblocked,
        ``blocked_br [N, I, M]``, ``blocked_ru [N, M, U]``); where fewer than J are reachable
        the nearest reachable one fills the rest (its phase front counted again), where none is
        the nearest edge users (:meth:`phase_targets`). ``[N, M]`` long for ``targets`` = 1,
        else ``[N, M, J]``."""
        J = min(targets, self.F)
        d2 = self._edge_distance2(uav_xy)  # [N, M, F]
        bs_clear = (~blocked_br).transpose(1, 2).to(self.dtype)  # [N, M, I]
        reach = (bs_clear @ self.membership.T.to(self.dtype) > 0) & ~blocked_ru[..., self.I :]
        far, idx = d2.masked_fill(~reach, math.inf).topk(J, -1, largest=False)
        idx = torch.where(torch.isinf(far), idx[..., :1], idx)
        idx = torch.where(torch.isinf(far[..., :1]), d2.topk(J, -1, largest=False).indices, idx)
        return idx[..., 0] if targets == 1 else idx

    def los_phases(
        self,
        uav_xy: torch.Tensor,
        link_geometry: tuple[torch.Tensor, torch.Tensor] | None = None,
        targets: int = 1,
        blocked: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Line-of-sight co-phasing of every ARIS at ``uav_xy [N, M, 2]`` toward its nearest edge
        user's cluster, from the known positions only (:func:`~marl_aris.physics.ris.los_cophase`,
        no CSI), ``[N, M, K]``; with ``targets`` J > 1 the superposed co-phasing toward its J
        nearest edge users' clusters (:meth:`target_clusters`). ``link_geometry`` is
        :attr:`SlotChannels.link_geometry` of a slot at ``uav_xy`` (computed here when not
        given). ``blocked``: the slot's ``(blocked_br [N, I, M], blocked_ru [N, M, U])``, known
        from the buildings and the positions (:meth:`blocked_hops`; no CSI): only the cascaded
        paths whose two hops are both clear are co-phased, toward the nearest edge users reached
        by one (:meth:`open_targets`; the ``los_map`` baseline); None: free space, every path
        (the blind ``los``)."""
        if not self.use_ris or self.F == 0:
            return torch.zeros(self.num_envs, self.M, self.K, dtype=self.dtype, device=self.device)
        sin_w, d = link_geometry or ris_link_geometry(uav_xy, self._far_xy, self._far_dz2)
        I = self.I
        if blocked is not None:
            target = self.open_targets(uav_xy, targets, *blocked)
            clear = (~blocked[0], ~blocked[1])
        else:
            target, clear = self.phase_targets(uav_xy, targets), None
        return los_cophase(
            sin_w[..., :I].transpose(1, 2),
            d[..., :I].transpose(1, 2),
            sin_w[..., I:],
            d[..., I:],
            self.K,
            self.cfg.channel.alpha_ris,
            self.members,
            self.member_mask,
            self.edge_user,
            target,
            clear,
        )

    def rng_state(self) -> dict:
        """Everything random the simulator holds, for exact checkpoint / resume."""
        state = {"noise": self.noise.get_state(), "layout": self.layout_rng_state()}
        for name, stream in zip(AUX_STREAMS, (self.csi_noise, self.user_noise)):
            if stream is not None:
                state[name] = stream.get_state()
        return state

    def layout_rng_state(self) -> list:
        """The states of the layout-resampling generators (the ``layout`` part of
        :meth:`rng_state`, without waiting for the noise worker)."""
        return [None if g is None else g.bit_generator.state for g in self._layout_rngs]

    def set_rng_state(self, state: dict) -> None:
        """Restore :meth:`rng_state`."""
        self.noise.set_state(state["noise"])
        for name, stream in zip(AUX_STREAMS, (self.csi_noise, self.user_noise)):
            if stream is not None and name in state:
                stream.set_state(state[name])
        for j, st in enumerate(state["layout"]):
            if st is not None:
                self._layout_rngs[j] = np.random.default_rng()
                self._layout_rngs[j].bit_generator.state = st

    def close(self) -> None:
        """Stop the noise worker threads."""
        for stream in (self.noise, self.csi_noise, self.user_noise):
            if stream is not None:
                stream.close()

    # ---------------------------------------------------------------------------------------
    # convenience
    # ---------------------------------------------------------------------------------------

    @property
    def user_names(self) -> list[str]:
        """``c0..c<I-1>, f0..f<F-1>``."""
        return self.layout.user_names

    def hover(self) -> torch.Tensor:
        """``[N, M]`` long, hover for every UAV."""
        return torch.full((self.num_envs, self.M), HOVER, dtype=torch.long, device=self.device)

    @property
    def half_area_m(self) -> float:
        """L/2."""
        return self.layout.area_m / 2.0

    def __repr__(self) -> str:
        return (
            f"BatchedSimulator(N={self.num_envs}, I={self.I}, M={self.M}, U={self.U}, "
            f"K={self.K}, O={self.O}, device={self.device})"
        )
