"""Scenario data model and layout builders."""

from marl_aris.scenario.layout import Layout
from marl_aris.scenario.layouts import LAYOUT_BUILDERS, build_layout

__all__ = ["LAYOUT_BUILDERS", "Layout", "build_layout"]
