"""Default viewer layouts, declared apart from the data and embedded in each .rrd.

:func:`episode_blueprint`: the 3-D scene with the ARIS phase bar charts under it, and the time
series (rates, reward, lambdas, violation flags) beside it, on the ``slot`` timeline.
:func:`training_blueprint`: the training curves on the ``episode`` timeline.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from marl_aris.record.episode import SLOT_TIMELINE

EPISODE_TIMELINE = "episode"
"""name of the per-episode timeline of training recordings"""

SCENE_SHARE = 3
"""relative width of the 3-D scene column (the time-series column has 2)"""
PLOT_SHARE = 2
"""relative width of the time-series column"""
PHASE_SHARE = 1
"""relative height of the phase bar charts under the scene (the scene has SCENE_SHARE)"""


def episode_blueprint(num_uavs: int) -> rrb.Blueprint:
    """The layout of an episode recording with ``num_uavs`` ARIS (one phase chart each)."""
    phases = [
        rrb.BarChartView(name=f"phases ARIS {m} (rad)", origin=f"phases/uav_{m}") for m in range(num_uavs)
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="scene", origin="world"),
                rrb.Tabs(*phases) if len(phases) > 1 else phases[0],
                row_shares=[SCENE_SHARE, PHASE_SHARE],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="rates (bps/Hz)", contents=["metrics/rates", "metrics/sum_rate"]),
                rrb.TimeSeriesView(name="reward", contents=["metrics/reward"]),
                rrb.TimeSeriesView(name="lambda", contents=["metrics/lambda"]),
                rrb.TimeSeriesView(
                    name="flags",
                    contents=["metrics/qos_violation", "metrics/safety_violation", "metrics/sic_ok"],
                ),
            ),
            column_shares=[SCENE_SHARE, PLOT_SHARE],
        ),
        rrb.TimePanel(timeline=SLOT_TIMELINE),
    )


def training_blueprint() -> rrb.Blueprint:
    """The layout of a training recording (entities under ``training/``)."""
    shown = [
        "training/reward",
        "training/sum_rate",
        "training/rates",
        "training/qos_violations",
        "training/safety_violations",
    ]
    return rrb.Blueprint(
        rrb.Grid(
            rrb.TimeSeriesView(name="episode reward", contents=["training/reward"]),
            rrb.TimeSeriesView(name="rates (bps/Hz)", contents=["training/sum_rate", "training/rates"]),
            rrb.TimeSeriesView(
                name="violations", contents=["training/qos_violations", "training/safety_violations"]
            ),
            rrb.TimeSeriesView(name="other", contents=["training/**"] + [f"- {p}" for p in shown]),
        ),
        rrb.TimePanel(timeline=EPISODE_TIMELINE),
    )
