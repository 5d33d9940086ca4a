"""Hydra search-path plugin of marl_aris: BenchMARL's command line finds the marl_aris tasks.

Hydra imports every module of the ``hydra_plugins`` namespace package it finds installed and
calls each :class:`~hydra.plugins.search_path_plugin.SearchPathPlugin` before composing a
config. This one acts only when the search path is BenchMARL's (``benchmarl.conf``, as
``python -m benchmarl.run`` and BenchMARL's reload from a checkpoint compose): it appends
:data:`marl_aris.benchmarl.CONF_DIR` (the ``task/marl_aris/<task>.yaml`` files) and, by importing
:mod:`marl_aris.benchmarl`, registers the tasks in BenchMARL's task registry. Any other hydra
application is left untouched (nothing imported).
"""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


def _is_benchmarl(search_path: ConfigSearchPath) -> bool:
    """Whether BenchMARL's own config folder is on ``search_path`` (``pkg://benchmarl.conf``, or
    the folder itself when its ``run.py`` is run as a script)."""
    return any(
        element.path is not None
        and element.path.replace("\\", "/").rstrip("/").endswith(("benchmarl.conf", "benchmarl/conf"))
        for element in search_path.get_path()
    )


class MarlArisBenchmarlSearchPath(SearchPathPlugin):
    """Appends the marl_aris BenchMARL task configs to BenchMARL's search path (module docstring)."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if not _is_benchmarl(search_path):
            return
        from marl_aris.benchmarl import CONF_DIR  # registers the tasks with BenchMARL

        search_path.append(provider="marl_aris", path=f"file://{CONF_DIR}")
