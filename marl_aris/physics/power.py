"""Best NOMA power split lambda on a fine grid, given the slot's channel gains (CSI-aware).

Used by the ``closed_form`` and ``exhaustive`` baselines. The rates of cluster f's users (its edge
user and the centre users of its BSs) depend only on the lambdas of its own BSs, so every cluster
is searched independently and all clusters at once. Each cluster maximises its share of eq. 12,

    J_f(lam_S) = (sum_{u in U_f} R_u) (1 - sum_{u in U_f} zeta_u / |U_f|),

which is the eq.-12 reward itself when one cluster holds every user (the paper's setup).
The grid is ``lam_j = 0.5 + j * step``, j = 1..J-1 (open interval (0.5, 1)). By default the
search is exact: every grid combination of the cluster's lambdas is evaluated. Rows are evaluated
in chunks whose temporaries (rows x candidates x the widest per-candidate tensor, the U rates or
the F x S gathered member terms) hold at most ``ELEMENT_BUDGET`` numbers each, so the memory of a
search is bounded whatever the number of cells. ``exact=False`` trades exactness for speed (the
exhaustive baseline's Monte Carlo reward map, ~10^6 rows): every ``stride``-th grid value jointly,
then the full-step grid within half a coarse spacing of the coarse optimum; it reaches ~99.9% of
the grid optimum on average but can miss an optimum that sits next to a QoS cliff. Clusters of
more than ``MAX_JOINT_BS`` BSs search one lambda shared by their BSs.
"""

from __future__ import annotations

import itertools
import operator

import torch

from marl_aris.physics.rates import (
    NomaTerms,
    cluster_weights,
    noma_terms,
    per_member,
    rates_from_sinr,
    sinr_from_terms,
)
from marl_aris.physics.reward import qos_violations

LAM_LOW, LAM_HIGH = 0.5, 1.0
"""bounds of a power split lambda_i, the edge user's share of BS i's power (paper constraint
(9g), 0.5 < lambda_i < 1; the action spaces accept the closed interval)"""
MAX_JOINT_BS = 2
"""clusters up to this size search every BS's lambda jointly; larger ones share one lambda"""
COARSE_SPACING = 0.05
"""lambda spacing of the coarse stage"""
ELEMENT_BUDGET = 2**24
"""numbers per temporary of a chunk of rows x candidates (64 MiB in float32, 128 MiB in
float64); a chunk allocates a few such temporaries"""
CONSTANT_ROUNDS = 4
"""rounds of coordinate ascent of :meth:`LambdaSearch.best_constant`"""


class LambdaSearch:
    """Reusable grid search for one cluster structure.

    Args:
        membership: ``[F, I]`` bool, BS i in cluster f.
        rate_min: ``[U]`` float, QoS rates of the users.
        step: fine grid step of lambda.
        inv_rho: 1/rho. enforce_sic: as :func:`~marl_aris.physics.rates.noma_rates`.
    """

    def __init__(
        self,
        membership: torch.Tensor,
        rate_min: torch.Tensor,
        step: float,
        inv_rho: float,
        enforce_sic: bool = False,
    ):
        device = membership.device
        F, I = membership.shape
        self.membership = membership
        self.rate_min = rate_min
        self.inv_rho = inv_rho
        self.enforce_sic = enforce_sic
        self.step = step
        self.J = int(round(0.5 / step))
        largest = int(membership.sum(1).max()) if F else 1
        self.slots = 1 if largest > MAX_JOINT_BS else max(largest, 1)
        # (cluster, slot) of every BS; slot = rank of the BS within its cluster (or 0 if shared)
        cluster = torch.full((I,), -1, dtype=torch.long, device=device)
        slot = torch.zeros(I, dtype=torch.long, device=device)
        for f in range(F):
            idx = torch.nonzero(membership[f]).flatten()
            cluster[idx] = f
            if self.slots > 1:
                slot[idx] = torch.arange(len(idx), device=device)
        self.bs_cluster = cluster.clamp_min(0)
        self.bs_slot = slot
        self.clustered = cluster >= 0
        self.weights = cluster_weights(membership, rate_min.dtype)
        self.members_per_cluster = self.weights.members.shape[1]
        # |U_f|: the centre users of the cluster's BSs and its edge user
        self.cluster_users = membership.sum(1).to(rate_min.dtype) + 1.0  # [F]
        self.stride = max(int(round(COARSE_SPACING / step)), 1)
        coarse = torch.arange(max(self.stride // 2, 1), self.J, self.stride, device=device)
        self.coarse = torch.tensor(
            list(itertools.product(coarse.tolist(), repeat=self.slots)), device=device
        )  # [C1, slots] grid indices
        offs = range(-(self.stride // 2), self.stride // 2 + 1)  # the coarse optimum's own cell
        self.offsets = torch.tensor(list(itertools.product(offs, repeat=self.slots)), device=device)
        full = range(1, self.J)
        self.full = torch.tensor(list(itertools.product(full, repeat=self.slots)), device=device)

    def _lam(self, j: torch.Tensor) -> torch.Tensor:
        """Grid indices ``[..., F, slots]`` -> lambdas ``[..., I]`` (0 for unclustered BSs)."""
        per_bs = j[..., self.bs_cluster, self.bs_slot]
        return (0.5 + per_bs.to(self.rate_min.dtype) * self.step) * self.clustered

    def _objective(self, terms: NomaTerms, lam: torch.Tensor) -> torch.Tensor:
        """J_f for candidate lambdas ``lam [N, C, I]`` -> ``[N, C, F]``: the rates and QoS
        violations of each cluster's users (its members' centre users and its edge user),
        gathered per member."""
        gamma, gamma_sic, _ = sinr_from_terms(terms, lam)
        w = terms.weights
        rates = rates_from_sinr(gamma, gamma_sic, w, self.enforce_sic)
        zeta = qos_violations(rates, self.rate_min).to(rates.dtype)
        I = lam.shape[-1]
        mask = w.member_mask.to(rates.dtype)
        r_sum = (per_member(rates, w.members) * mask).sum(-1) + rates[..., I:]
        violations = (per_member(zeta, w.members) * mask).sum(-1) + zeta[..., I:]
        return r_sum * (1.0 - violations / self.cluster_users)

    def _rows(self, candidates: int) -> int:
        """Rows per chunk for ``candidates`` candidates (:data:`ELEMENT_BUDGET`)."""
        F, S = self.membership.shape[0], self.members_per_cluster
        return max(ELEMENT_BUDGET // (candidates * max(len(self.rate_min), F * S)), 1)

    def __call__(self, gain: torch.Tensor, gain_int: torch.Tensor, exact: bool = True) -> torch.Tensor:
        """Best lambdas for one slot's gains.

        Args:
            gain, gain_int: ``[N, I, U]`` float, as :func:`~marl_aris.physics.rates.noma_sinr`.
            exact: evaluate every grid combination (default), or search coarse-to-fine.

        Returns:
            ``[N, I]`` float lambdas on the grid (0 for BSs outside every cluster).
        """
        if self.membership.shape[0] == 0:  # no cluster: no lambda to choose
            return gain.new_zeros(gain.shape[:2])
        if not exact:
            return self._coarse_to_fine(gain, gain_int)
        rows = self._rows(len(self.full))
        return torch.cat(
            [
                self._best_of(gain[a : a + rows], gain_int[a : a + rows], self.full)
                for a in range(0, gain.shape[0], rows)
            ]
        )

    def best_constant(self, gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        """The grid lambdas, one per BS and the same in every row, that maximise the mean of J_f
        over the rows (e.g. the gains of many slots): the constant power split of a policy
        without CSI (the ``los`` baseline).

        Every cluster at once: the best of the coarse joint grid (spacing ``COARSE_SPACING``),
        then coordinate ascent over the full 1-D grid of each of the cluster's lambdas in turn
        until no lambda changes (at most ``CONSTANT_ROUNDS`` rounds).

        Args:
            gain, gain_int: ``[R, I, U]`` float, as :meth:`__call__`, one row per sampled slot.

        Returns:
            ``[I]`` float lambdas on the grid (0 for BSs outside every cluster).
        """
        return self.best_constant_of(self.terms(gain, gain_int))

    def best_constant_of(self, terms: NomaTerms) -> torch.Tensor:
        """:meth:`best_constant` from the rows' lambda-independent terms (:meth:`terms`; rows
        of several calls concatenated with :func:`~marl_aris.physics.rates.cat_terms`): O(I)
        numbers per row where the gains hold O(I U)."""
        F = self.membership.shape[0]
        if F == 0:
            return terms.own.new_zeros(terms.own.shape[-1])
        device = terms.own.device
        cols = torch.arange(F, device=device)
        coarse = self.coarse.unsqueeze(1).expand(-1, F, -1)  # [C1, F, S]
        j = self.coarse[self._mean_objective(terms, coarse).argmax(0)]  # [F, S]
        grid = torch.arange(1, self.J, device=device)
        for _ in range(CONSTANT_ROUNDS):
            before = j.clone()
            for s in range(self.slots):
                cand = j.unsqueeze(0).repeat(len(grid), 1, 1)  # [C, F, S]
                cand[:, :, s] = grid.unsqueeze(1)
                j = cand[self._mean_objective(terms, cand).argmax(0), cols]
            if torch.equal(j, before):
                break
        return self._lam(j)

    def mean_objective(
        self, gain: torch.Tensor, gain_int: torch.Tensor, candidates: torch.Tensor
    ) -> torch.Tensor:
        """Mean over the rows ``gain, gain_int [R, I, U]`` of J_f for grid-index candidates
        ``[C, F, S]`` (the same in every row) -> ``[C, F]``."""
        return self._mean_objective(self.terms(gain, gain_int), candidates)

    def _mean_objective(self, terms: NomaTerms, candidates: torch.Tensor) -> torch.Tensor:
        """:meth:`mean_objective` on the rows' terms (:meth:`terms`), in chunks of rows."""
        C = candidates.shape[0]
        lam = self._lam(candidates).unsqueeze(0)  # [1, C, I]
        R = terms.own.shape[0]
        rows = self._rows(C)
        total: torch.Tensor | float = 0.0
        for a in range(0, R, rows):
            chunk = terms.map_rows(operator.itemgetter(slice(a, a + rows)))
            total = total + self._objective(chunk, lam).sum(0)
        return torch.as_tensor(total) / R

    def terms(self, gain: torch.Tensor, gain_int: torch.Tensor) -> NomaTerms:
        """The rows' lambda-independent :class:`NomaTerms` (gains ``[R, I, U]``), with a
        candidate dimension (dim 1)."""
        terms = noma_terms(gain, gain_int, self.membership, self.inv_rho, self.weights)
        return terms.map_rows(lambda t: t.unsqueeze(1))

    def _best_of(self, gain, gain_int, candidates: torch.Tensor) -> torch.Tensor:
        """The best of grid-index combinations ``candidates [C, S]`` shared by every row."""
        N, F = gain.shape[0], self.membership.shape[0]
        cand = candidates.view(1, -1, 1, self.slots).expand(N, -1, F, -1)  # [N, C, F, S]
        best = self._objective(self.terms(gain, gain_int), self._lam(cand)).argmax(1)  # [N, F]
        return self._lam(candidates[best])

    def _coarse_to_fine(self, gain: torch.Tensor, gain_int: torch.Tensor) -> torch.Tensor:
        N, F = gain.shape[0], self.membership.shape[0]
        terms = self.terms(gain, gain_int)
        coarse = self.coarse.view(1, -1, 1, self.slots).expand(N, -1, F, -1)  # [N, C1, F, S]
        best = self._objective(terms, self._lam(coarse)).argmax(1)  # [N, F]
        j0 = self.coarse[best]  # [N, F, S]
        fine = (j0.unsqueeze(1) + self.offsets.view(1, -1, 1, self.slots)).clamp(1, self.J - 1)
        best = self._objective(terms, self._lam(fine)).argmax(1)  # [N, F]
        j = torch.gather(fine, 1, best.view(N, 1, F, 1).expand(-1, 1, -1, self.slots)).squeeze(1)
        return self._lam(j)
