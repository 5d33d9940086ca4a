"""The algorithm's options from the run's config: the values of the ``train.*`` keys, by name.

:class:`~marl_aris.algo.losses.LossOptions` and :class:`~marl_aris.algo.update.UpdateOptions`
have no defaults of their own: each field takes the ``train.*`` key of its name, so the defaults
live once, in :class:`~marl_aris.config.train.TrainConfig` (``algo/`` imports nothing from
``config/``; the values are passed in here).
"""

from __future__ import annotations

import dataclasses

from marl_aris.algo.losses import LossOptions
from marl_aris.algo.update import UpdateOptions
from marl_aris.config.train import TrainConfig


def _values(cls: type, t: TrainConfig | None, overrides: dict) -> dict:
    """``train.<field>`` of ``t`` for every field of the dataclass ``cls``, ``overrides`` on top."""
    unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise TypeError(f"{cls.__name__} has no field {sorted(unknown)[0]!r}")
    t = TrainConfig() if t is None else t
    return {f.name: overrides.get(f.name, getattr(t, f.name)) for f in dataclasses.fields(cls)}


def loss_options(t: TrainConfig | None = None, **overrides) -> LossOptions:
    """The loss's options from ``t`` (default: the defaults), fields in ``overrides`` replaced."""
    return LossOptions(**_values(LossOptions, t, overrides))


def update_options(t: TrainConfig | None = None, **overrides) -> UpdateOptions:
    """The update's options from ``t`` (default: the defaults), fields in ``overrides`` replaced."""
    return UpdateOptions(**_values(UpdateOptions, t, overrides))
