"""Compare controllers on scenarios: orchestration (``run``), files (``outputs``), page (``page``), the table."""

from cwstab.artifacts.metrics_csv import HEADER as METRICS_HEADER
from cwstab.artifacts.trajectories_csv import HEADER as TRAJ_HEADER
from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import CompareResult, run_compare, total_sim_seconds
from cwstab.controllers.registry import CONTROLLER_NAMES

__all__ = [
    "CONTROLLER_NAMES",
    "METRICS_HEADER",
    "TRAJ_HEADER",
    "CompareResult",
    "run_compare",
    "total_sim_seconds",
    "write_compare_outputs",
]
