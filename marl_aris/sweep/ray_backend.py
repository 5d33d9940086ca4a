"""The ``ray`` backend: each job a Ray task with the job's CPUs and GPUs as its resources.

``pip install 'marl-aris[ray]'``. Without an address a local Ray instance is started for the
sweep and shut down after it (:mod:`marl_aris.ray_cluster`); with one (``auto``, ``host:6379``,
``ray://host:10001``) the jobs go to that cluster, whose workers need ``marl_aris`` installed and
must see the run folders. Ray places the tasks (a GPU task gets its own ``CUDA_VISIBLE_DEVICES``)
and each task runs in a fresh worker process (``max_calls=1``), so a job's CUDA memory is released
when it ends.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Future

from marl_aris.ray_cluster import connect, is_local, ray_module
from marl_aris.sweep.backend import JobResources

log = logging.getLogger("marl_aris.sweep")


NEEDS_RAY = ("--backend ray", "or use --backend local")
"""what needs Ray and what to do instead, in the message when it is not installed"""


def _ray():
    return ray_module(*NEEDS_RAY)


class RayBackend:
    """Ray tasks on a local instance or a running cluster.

    Args:
        address: a running cluster's address; None starts a local instance (no dashboard).
    """

    name = "ray"

    def __init__(self, address: str | None = None):
        self.address = address
        self._started = False
        self._options: dict = {}
        self._remotes: dict[Callable, object] = {}
        self._refs: list = []

    def connect(self) -> None:
        """Join the Ray instance this process is connected to, or start / join one."""
        self._started = connect(self.address, "--address", *NEEDS_RAY)

    def gpus(self) -> float:
        """GPUs of the cluster."""
        return float(_ray().cluster_resources().get("GPU", 0.0))

    def start(self, resources: JobResources) -> str:
        """Set the tasks' resources; a local instance gets at most the cores it has per job."""
        ray = _ray()
        total = ray.cluster_resources()
        cpus, gpus = float(total.get("CPU", 0.0)), float(total.get("GPU", 0.0))
        num_cpus = resources.num_cpus
        if num_cpus > cpus:
            if self._local():
                num_cpus = cpus  # one machine: a job that asks for more cores than it has never starts
            else:
                log.warning(
                    "a job asks for %g CPUs but the cluster has %g now: jobs wait until the cluster grows",
                    num_cpus,
                    cpus,
                )
        self._options = {"num_cpus": num_cpus, "num_gpus": resources.num_gpus, "max_calls": 1}
        gcs = ray.get_runtime_context().gcs_address
        where = (
            f"started a local Ray instance at {gcs}"
            if self._local()
            else f"connected to the Ray cluster at {gcs}"
        )
        return (
            f"ray backend (Ray {ray.__version__}): {where} with {cpus:g} CPU(s), {gpus:g} "
            f"GPU(s); each job a Ray task with {num_cpus:g} CPU(s), {resources.num_gpus:g} GPU(s)"
        )

    def _local(self) -> bool:
        """Whether this backend started the Ray instance itself, on this machine."""
        return is_local(self._started, self.address)

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` as a Ray task."""
        ray = _ray()
        if fn not in self._remotes:
            self._remotes[fn] = ray.remote(**self._options)(fn)
        ref = self._remotes[fn].remote(*args)
        self._refs.append(ref)
        return ref.future()

    def close(self, cancel: bool) -> None:
        """Cancel unfinished tasks when ``cancel``; shut down an instance this backend started."""
        ray = _ray()
        if cancel and ray.is_initialized():
            for ref in self._refs:
                ray.cancel(ref, force=True)
        self._refs.clear()
        if self._started:
            ray.shutdown()
            self._started = False
