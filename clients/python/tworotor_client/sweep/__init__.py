"""Parameter sweeps of the two-rotor closed loop over the project's FMUs.

One grid point is one closed-loop co-simulation of ``TwoRotorController.fmu`` and
``TwoRotorPlant.fmu`` (FMI 2.0 co-simulation), coupled as ``tworotor cosim`` and ``tworotor
simulate`` couple them (Gauss-Seidel, controller first, communication step = the controller's
``Ts``, 0.0243 s by default) and reported as one row of metrics (``metrics``: overshoot, 2 %
settling time and IAE of the scenario's first step, the estimation index P).

Sample k records t_k, the reference, the plant's ``theta`` at t_k (before its step: the
unquantized encoder truth) and the controller's ``theta_hat`` computed at t_k, which is the
sampling of ``tworotor simulate`` (which records the quantized encoder angle instead).

The scenarios (``step:X``, ``paper-steps``), the parameter typing and the metrics are the
core's, through the ``tworotor`` module. Parameters are given by name: a bare name (``kp``,
``viscous``) sets every FMU's parameter of that name (``r_a``, ``r_g`` and ``u_nom`` exist in
both), a prefixed name (``controller.kp``, ``plant.r_a``) that FMU's only; values take the
variable's type (an Integer must be whole, a Boolean true/false or 1/0).

One job per module: ``grid`` (``--param`` specs, the Cartesian product), ``scenarios``,
``metrics``, ``fmus`` (the FMU files, and their bytes for Dask workers), ``engines`` (native
batches, and one point), ``fmpy_engine``, ``batching`` (points per task), ``store`` (the CSV,
resume), ``progress``, ``run`` (``run_sweep``: in this process or on Dask), ``cluster`` (Dask),
``plot`` and ``cli``. The same point gives bit-identical metrics in-process and on any worker.

Needs the ``[sweep]`` extra (Dask, fmpy and the ``tworotor`` module).
"""

from __future__ import annotations

from .. import _sweep_extra  # noqa: F401  (raises MissingExtra naming the [sweep] extra)
from .batching import TASK_SECONDS, batch_size
from .cli import add_sweep_arguments, main, sweep_main
from .engines import DEFAULT_TS, ENGINES, run_point, simulate
from .fmus import CONTROLLER_FILE, PLANT_FILE
from .grid import ParamSpecError, grid_points, parse_param_spec
from .metrics import METRICS, step_metrics
from .plot import plot_sweep
from .run import IN_PROCESS_SECONDS, run_sweep, sweep_results
from .scenarios import Scenario, parse_scenario

__all__ = [
    "METRICS",
    "ENGINES",
    "TASK_SECONDS",
    "IN_PROCESS_SECONDS",
    "CONTROLLER_FILE",
    "PLANT_FILE",
    "DEFAULT_TS",
    "batch_size",
    "Scenario",
    "parse_scenario",
    "ParamSpecError",
    "parse_param_spec",
    "grid_points",
    "simulate",
    "run_point",
    "step_metrics",
    "run_sweep",
    "sweep_results",
    "plot_sweep",
    "add_sweep_arguments",
    "sweep_main",
    "main",
]
