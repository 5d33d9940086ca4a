"""Sweeps: many training runs over a grid of config values and seeds, on a local process pool or
on Ray.

Typical use (``marl-aris sweep`` does exactly this)::

    jobs = make_jobs("configs/paper.yaml", {"channel.tx_power_dbm": [10, 20]}, seeds=3,
                     out_dir="sweeps/pt")
    results = run_jobs(jobs, backend="ray")          # or "local"
    write_results(results, "sweeps/pt")              # results.csv, aggregate.csv

A second call with the same arguments reruns only the jobs that have no ``summary.json`` yet.
"""

from marl_aris.sweep.aggregate import AGGREGATE_NAME, RESULTS_NAME, write_results
from marl_aris.sweep.grid import job_name, make_jobs, parse_grid
from marl_aris.sweep.jobs import JobResources, JobResult, TrainJob, run_jobs, train_job

__all__ = [
    "AGGREGATE_NAME",
    "JobResources",
    "JobResult",
    "RESULTS_NAME",
    "TrainJob",
    "job_name",
    "make_jobs",
    "parse_grid",
    "run_jobs",
    "train_job",
    "write_results",
]
