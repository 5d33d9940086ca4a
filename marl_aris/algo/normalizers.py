"""Running mean / variance normalisers for observations, the critic's state and value targets.

The paper's state holds raw rates in bps/Hz next to positions scaled to [-1, 1], and the
discounted return of eq. 12 rewards is in the hundreds, so inputs and value targets are
standardised with statistics accumulated over training (as Gymnasium's ``NormalizeObservation``
and MAPPO's ``ValueNorm``). Statistics are kept in float64 and merged batch by batch with the
parallel-variance formula of Chan et al. (1979)::

    delta = mean_b - mean;   n' = n + n_b
    mean' = mean + delta n_b / n'
    var'  = (var n + var_b n_b + delta^2 n n_b / n') / n'
"""

from __future__ import annotations

import math

import torch

VAR_EPS = 1e-8
"""added to the variance before the square root (Gymnasium ``NormalizeObservation``)"""
COUNT_INIT = 1e-4
"""initial pseudo-count, so the first batch dominates the unit prior (Gymnasium ``RunningMeanStd``)"""
OBS_CLIP = 10.0
"""normalised observations are clipped to [-OBS_CLIP, OBS_CLIP] (Gymnasium ``NormalizeObservation``)"""


class RunningMeanStd:
    """Running mean and variance over the leading dimensions of batches of shape ``[..., *shape]``.

    Args:
        shape: shape of one sample (``()`` for scalars such as returns).
        device: torch device of the statistics.
    """

    def __init__(self, shape: tuple[int, ...], device: torch.device | str = "cpu"):
        self.shape = tuple(shape)
        self.mean = torch.zeros(self.shape, dtype=torch.float64, device=device)
        self.var = torch.ones(self.shape, dtype=torch.float64, device=device)
        self.count = COUNT_INIT
        self._refresh()

    def _refresh(self) -> None:
        """Cache mean and std in float32, the dtype of the networks' inputs."""
        self._mean32 = self.mean.float()
        self._std32 = self.std.float()

    def update(self, x: torch.Tensor) -> None:
        """Merge the samples ``x [..., *shape]`` into the statistics."""
        x = x.detach().reshape(-1, *self.shape).to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        mean_b = x.mean(0)
        var_b = x.var(0, unbiased=False)
        delta = mean_b - self.mean
        total = self.count + n
        self.mean = self.mean + delta * (n / total)
        self.var = (self.var * self.count + var_b * n + delta.square() * (self.count * n / total)) / total
        self.count = total
        self._refresh()

    @property
    def std(self) -> torch.Tensor:
        """``sqrt(var + VAR_EPS)``, float64, ``shape``."""
        return (self.var + VAR_EPS).sqrt()

    def normalize(self, x: torch.Tensor, clip: float | None = OBS_CLIP) -> torch.Tensor:
        """``(x - mean) / std`` of float32 ``x``, optionally clipped to ``[-clip, clip]``."""
        y = (x - self._mean32).div_(self._std32)
        return y if clip is None else y.clamp_(-clip, clip)

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`normalize` without clipping: ``y std + mean`` (float32)."""
        return torch.addcmul(self._mean32, y, self._std32)

    def to(self, device: torch.device | str) -> RunningMeanStd:
        """Move the statistics to ``device`` (in place); returns self."""
        self.mean, self.var = self.mean.to(device), self.var.to(device)
        self._refresh()
        return self

    def state_dict(self) -> dict:
        return {"mean": self.mean.clone(), "var": self.var.clone(), "count": float(self.count)}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`. Statistics no update produces are a ValueError naming the
        entry: a shape that differs (both named), a negative or non-finite variance, a count
        that is not a finite number > 0 (every update adds to :data:`COUNT_INIT`)."""
        mean = torch.as_tensor(state["mean"])
        var = torch.as_tensor(state["var"])
        if tuple(mean.shape) != self.shape:
            raise ValueError(f"normaliser shape {list(mean.shape)} does not match {list(self.shape)}")
        if tuple(var.shape) != self.shape:
            raise ValueError(f"normaliser variance shape {list(var.shape)} does not match {list(self.shape)}")
        if var.is_complex() or not bool((var >= 0).all()) or not bool(torch.isfinite(var).all()):
            raise ValueError("normaliser variance holds negative or non-finite values")
        count = state["count"]
        if isinstance(count, bool) or not isinstance(count, (int, float)) or not 0 < count < math.inf:
            raise ValueError(f"normaliser count is {count!r}; it must be a finite number > 0")
        self.mean = mean.to(self.mean)
        self.var = var.to(self.var)
        self.count = float(count)
        self._refresh()
