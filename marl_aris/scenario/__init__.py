"""Scenario data model and layout builders."""

from marl_aris.scenario.build import LAYOUT_BUILDERS, build_layout
from marl_aris.scenario.layout import Layout

__all__ = ["LAYOUT_BUILDERS", "Layout", "build_layout"]
