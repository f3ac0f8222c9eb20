"""reduction: the two-step simplification of bond-graph models (Ragusila and Emami 2014, sec. 3).

Step 1, the element sweep (:func:`run_sweep`): for every subset c of candidate
elements, zero their parameters in the parameter vector of one compiled model,
simulate (batched, never recompiled) and score::

    J(c) = sum_k sum_j ( s (y_j^c(t_k) - y_j^0(t_k)) )^2     (deg^2 for angles, s = 180/pi)

Step 2, the energy-trajectory ranking (:func:`rank_by_energy`)::

    E_b(t) = integral_0^t |e_b f_b| dt,   E = U S V^T,   I_b = sum_i s_i^2 |V_bi|

sorted and split into stages wherever ``I_(j) / I_(j+1) > r``; the MORA
activity index (:func:`activity_index`) as a second opinion.

Then :func:`reduce_graph` cuts the bonds of the dropped stages and returns a
bond graph that freezes, derives and compiles on its own.

Public API
----------
run_sweep(model, base_params, x0, t_eval, elements, ...) -> SweepResult
rank_by_energy(t, P, bond_names, r=1.5, signed=False, bonds=None) -> EnergyRanking
activity_index(t, P, names, threshold=0.99, bonds=None) -> ActivityRanking
power_matrix(result, system_or_model, bonds=None, run=None) -> (t, P, names)
energy_trajectories(t, P, signed=False) -> E
reduce_graph(graph, remove, zero=None, ...) -> BondGraph
plan_reduction(graph, remove, zero=None) -> ReductionPlan
copy_graph(graph, name=None) -> BondGraph
run_parameter_sweep(model, P, x0, t_eval, test=..., executor=...) -> ParameterSweepResult
make_executor(workers=None, scheduler=None) -> Executor   (in-process, processes, Dask)
"""

from .energy import (
    ActivityRanking,
    EnergyRanking,
    activity_index,
    energy_trajectories,
    power_matrix,
    rank_by_energy,
    stages_of,
)
from .errors import ReductionError
from .executors import (
    DaskExecutor,
    Executor,
    InProcessExecutor,
    ProcessExecutor,
    chunk_size_for,
    make_executor,
)
from .psweep import (
    STATUS_INVALID,
    MetricPlan,
    ParameterSweepResult,
    run_parameter_sweep,
    simulate_metrics,
)
from .reduce import ReductionPlan, copy_graph, plan_reduction, reduce_graph
from .sweep import STATUS_NONFINITE_TEST, SweepResult, run_sweep

__all__ = [
    "run_sweep", "SweepResult", "STATUS_NONFINITE_TEST",
    "rank_by_energy", "EnergyRanking", "stages_of", "activity_index", "ActivityRanking",
    "energy_trajectories", "power_matrix",
    "reduce_graph", "plan_reduction", "copy_graph", "ReductionPlan",
    "ReductionError",
    "run_parameter_sweep", "ParameterSweepResult", "MetricPlan", "simulate_metrics",
    "STATUS_INVALID",
    "Executor", "InProcessExecutor", "ProcessExecutor", "DaskExecutor", "make_executor",
    "chunk_size_for",
]
