"""The result tables' schemas (pyarrow) and the Optuna user attributes they are rebuilt from.

``trials.parquet``, one row per trial (PRUNED and FAIL included; WAITING ones are not trials yet):

==========================  =========================  ===============================================
column                      dtype                      meaning
==========================  =========================  ===============================================
trial                       int64                      Optuna trial number
state                       string                     COMPLETE, PRUNED, FAIL or RUNNING
prune_reason                string (null)              why the surrogate pruned it (PRUNED only)
error                       string (null)              the failure message, one line (FAIL only)
traceback                   string (null)              the failure's whole traceback (FAIL only, when there was one)
n_legs                      int64                      leg count
directions                  list<float64>              n*3 unit leg axes, row-major x, y, z per leg
force_limits                list<float64>              n peak leg forces, newtons
morphology                  string                     generator spec (or name) of the morphology
generator                   string                     generator that made it
seed                        int64 (null)               the seed that made this morphology (null: none)
reference                   string (null)              a reference design's spec (``references:``; null: sampled)
eta ... disturbance_bound_n float64 (null)             surrogate metrics (null when not computed)
param_<name>                float64 / int64 / string   search-space parameters (null when not used)
objective_<metric>          float64 (null)             objective values (COMPLETE only)
surrogate_seconds           float64 (null)             time to compute the surrogate metrics
train_seconds               float64 (null)             training time summed over tasks
eval_seconds                float64 (null)             evaluation time summed over tasks
wall_seconds                float64 (null)             the worker's wall time for the whole evaluation
datetime_start              timestamp[us, UTC] (null)  when the driver asked for the trial
datetime_complete           timestamp[us, UTC] (null)  when the driver told its result
worker                      string (null)              host (serial) or Ray node id that evaluated it
==========================  =========================  ===============================================

``evaluations.parquet``: one row per COMPLETE trial, task and controller (:data:`EVALUATIONS_SCHEMA`).
Rows that ``codesign rescore`` added to a finished study (a controller run on its bodies after the
fact) live in ``rescored.parquet`` beside it, with the same schema, and are merged in whenever
the table is rebuilt. Tables written before controllers were named have no ``controller``
column: their rows are the ``cmaes`` controller's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pyarrow as pa

from codesign.control.controllers import LEGACY_CONTROLLER  # the controller of rows that name none
from codesign.sim.metrics import METRICS as _TASK_METRICS

__all__ = [
    "SURROGATE_COLUMNS", "EVALUATION_METRICS", "TRIAL_STATES", "PARAM_TYPES", "EVALUATIONS_SCHEMA", "LEARNING_CURVES_SCHEMA",
    "trials_schema", "param_column", "objective_column", "objective_key", "ATTR_SEEDS", "ATTR_MORPHOLOGY", "ATTR_SURROGATE",
    "ATTR_PRUNE_REASON", "ATTR_REFERENCE", "ATTR_ERROR", "ATTR_TRACEBACK", "ATTR_INTERRUPTED", "ATTR_REDO_OF", "ATTR_RUN", "ATTR_EVALUATIONS",
    "STUDY_ATTR", "INTERRUPTED_MESSAGE", "PROTOCOL_COLUMNS", "LEGACY_EVALUATIONS_SCHEMA", "CONTROLLER_COLUMNS",
    "ENVIRONMENT_COLUMNS",
    "LEGACY_CONTROLLER",
    "LEGACY_LEARNING_CURVES_SCHEMA", "EPISODES_SCHEMA", "EPISODES_FILE",
]

# Optuna user attributes written by the driver (codesign.study.driver) and read back here; the
# storage is the single source of truth, the tables are views of it.
ATTR_SEEDS = "seeds"                # {"morphology", "train", "eval"}
ATTR_MORPHOLOGY = "morphology"      # {"spec", "name", "generator", "n_legs", "seed", "key", "directions", "force_limits"}
ATTR_SURROGATE = "surrogate"        # {metric: value, ..., "seconds": float}
ATTR_PRUNE_REASON = "prune_reason"  # str
ATTR_REFERENCE = "reference"        # generator spec of a reference design (the spec's references:), e.g. "thomson:12"
ATTR_ERROR = "error"                # str: one line
ATTR_TRACEBACK = "traceback"        # str: the whole traceback of a FAIL trial's error
ATTR_INTERRUPTED = "interrupted"    # true on trials a killed driver left RUNNING
ATTR_REDO_OF = "redo_of"            # number of the interrupted trial this one redoes
ATTR_RUN = "run"                    # {"worker", "wall_seconds", "train_seconds", "eval_seconds", "environment"}
ATTR_EVALUATIONS = "evaluations"    # list of evaluate_morphology result dicts
STUDY_ATTR = "codesign"             # study user attribute: {"design_hash", "evaluator", "spec", ...}
INTERRUPTED_MESSAGE = "interrupted: driver stopped"

TRIAL_STATES = ("COMPLETE", "PRUNED", "FAIL", "RUNNING")

#: Surrogate metric columns in table order: the metrics of ``codesign.isotropy.SURROGATE_METRICS``
#: (their definition), the isotropy ratios first. Restated rather than imported so that reading a
#: table never loads the isotropy solvers; a test keeps the two the same set.
SURROGATE_COLUMNS = (
    "eta", "eta_exact", "eta_ellipsoid", "eta_mvee", "thomson_energy", "min_leg_angle_deg",
    "a_min", "a_max", "a_min_exact", "a_max_exact", "disturbance_bound_n",
)
#: Per-task metrics of evaluations.parquet; each also has ``_lo`` and ``_hi`` (95% interval).
EVALUATION_METRICS = _TASK_METRICS

#: Search-space parameter kinds (codesign.study.search_space) -> column dtype.
PARAM_TYPES = {"float": pa.float64(), "int": pa.int64(), "str": pa.string()}

_TIMESTAMP = pa.timestamp("us", tz="UTC")

_TRIALS_HEAD = [
    pa.field("trial", pa.int64(), nullable=False),
    pa.field("state", pa.string(), nullable=False),
    pa.field("prune_reason", pa.string()),
    pa.field("error", pa.string()),
    pa.field("traceback", pa.string()),
    pa.field("n_legs", pa.int64()),
    pa.field("directions", pa.list_(pa.float64())),
    pa.field("force_limits", pa.list_(pa.float64())),
    pa.field("morphology", pa.string()),
    pa.field("generator", pa.string()),
    pa.field("seed", pa.int64()),
    pa.field("reference", pa.string()),
    *[pa.field(name, pa.float64()) for name in SURROGATE_COLUMNS],
]
_TRIALS_TAIL = [
    pa.field("surrogate_seconds", pa.float64()),
    pa.field("train_seconds", pa.float64()),
    pa.field("eval_seconds", pa.float64()),
    pa.field("wall_seconds", pa.float64()),
    pa.field("datetime_start", _TIMESTAMP),
    pa.field("datetime_complete", _TIMESTAMP),
    pa.field("worker", pa.string()),
]


def param_column(name: str) -> str:
    return f"param_{name}"


def objective_column(metric: str) -> str:
    return f"objective_{metric}"


def objective_key(objective: Mapping) -> str:
    """What names a spec objective's column (``objective_<key>``): its metric, or ``<controller>.<metric>``
    when it names a controller (``ObjectiveSpec.key``; this reads the plain spec.yaml form)."""
    controller = objective.get("controller")
    return objective["metric"] if controller is None else f"{controller}.{objective['metric']}"


def trials_schema(param_types: Mapping[str, str], objective_metrics: Sequence[str]) -> pa.Schema:
    """The trials table schema for a search space's parameters and a study's objective metrics."""
    unknown = {k: v for k, v in param_types.items() if v not in PARAM_TYPES}
    if unknown:
        raise ValueError(f"parameter kinds must be one of {', '.join(PARAM_TYPES)}, got {unknown}")
    params = [pa.field(param_column(k), PARAM_TYPES[v]) for k, v in param_types.items()]
    objectives = [pa.field(objective_column(m), pa.float64()) for m in objective_metrics]
    return pa.schema(_TRIALS_HEAD + params + objectives + _TRIALS_TAIL)


#: ``learning_curves.parquet``: one row per COMPLETE trial, task and training generation.
LEARNING_CURVES_SCHEMA = pa.schema([
    pa.field("trial", pa.int64(), nullable=False),
    pa.field("task", pa.string(), nullable=False),
    pa.field("generation", pa.int64(), nullable=False),
    pa.field("best", pa.float64()),
    pa.field("mean", pa.float64()),
    pa.field("policy", pa.float64()),      # train fitness of the CMA-ES mean
    pa.field("val", pa.float64()),         # validation score of the mean (null where not checked)
    pa.field("sim_steps", pa.int64()),     # physics steps so far (training and validation)
    pa.field("evaluations", pa.int64()),
    pa.field("seconds", pa.float64()),
    pa.field("controller", pa.string()),   # the controller that learned (tables without it: cmaes)
])

EVALUATIONS_SCHEMA = pa.schema([
    pa.field("trial", pa.int64(), nullable=False),
    pa.field("task", pa.string(), nullable=False),
    # The controller's name in the study (its type unless the spec named it; codesign.control.base).
    pa.field("controller", pa.string()),
    pa.field("n_legs", pa.int64()),
    pa.field("eta", pa.float64()),
    pa.field("eta_exact", pa.float64()),
    *[pa.field(f"{m}{s}", pa.float64()) for m in EVALUATION_METRICS for s in ("", "_lo", "_hi")],
    pa.field("episodes", pa.int64()),
    pa.field("diverged_episodes", pa.int64()),
    pa.field("train_seconds", pa.float64()),
    pa.field("eval_seconds", pa.float64()),
    pa.field("train_seed", pa.int64()),
    pa.field("eval_seed", pa.int64()),
    # The training protocol as run (codesign.control.training): equal compute is checkable per row.
    pa.field("observation", pa.string()),
    pa.field("train_generations", pa.int64()),
    pa.field("train_sim_steps", pa.int64()),
    pa.field("eval_sim_steps", pa.int64()),
    pa.field("core_seconds", pa.float64()),
    pa.field("train_hit_wall_cap", pa.bool_()),
    pa.field("train_init", pa.string()),
    pa.field("train_val_metric", pa.string()),
    pa.field("train_init_val", pa.float64()),
    pa.field("train_val", pa.float64()),
    pa.field("train_chosen_generation", pa.int64()),
    pa.field("controller_type", pa.string()),
    # Every physics step the controller simulated for this body and task: learning, the held-out
    # episodes and planning rollouts.
    pa.field("sim_steps", pa.int64()),
    pa.field("controller_settings", pa.string()),  # JSON: the controller's settings as run
    pa.field("controller_record", pa.string()),    # JSON: the controller's own record of the run
    # The numerical environment that computed the row (codesign.environment.environment_id; meta.json
    # ``environments`` maps it to its record); null for rows written before workers reported it.
    pa.field("environment", pa.string()),
    # How the row's held-out episodes were drawn across bodies (codesign.sim.tasks.EVAL_DRAWS): "shared"
    # (every body of a leg count plays the same episodes; every row written before draws existed) or
    # "per_body" (the body's own stream).
    pa.field("eval_draw", pa.string()),
])
#: ``episodes.parquet``: one row per body, task, controller and held-out episode, for controllers
#: whose evaluation rows do not keep their episodes (``codesign episodes`` replays their stored
#: artefacts on the same episodes; the rows of later controllers keep them in ``controller_record``).
EPISODES_FILE = "episodes.parquet"
EPISODES_SCHEMA = pa.schema([
    pa.field("trial", pa.int64(), nullable=False),
    pa.field("task", pa.string(), nullable=False),
    pa.field("controller", pa.string(), nullable=False),
    pa.field("episode", pa.int64(), nullable=False),   # index in the eval stream of the row's eval_seed
    pa.field("eval_seed", pa.int64()),
    pa.field("tracking_error_mps", pa.float64()),
    pa.field("relative_distance_error", pa.float64()),
    pa.field("success", pa.bool_()),
    pa.field("cot", pa.float64()),
    pa.field("stabilization_distance_m", pa.float64()),
    pa.field("diverged", pa.bool_()),
])
#: Columns that tables written before controllers were plug-ins lack (their rows are cmaes's).
CONTROLLER_COLUMNS = ("controller", "controller_type", "sim_steps", "controller_settings", "controller_record")
#: Columns of EVALUATIONS_SCHEMA that tables written before workers reported their numerical environment lack.
ENVIRONMENT_COLUMNS = ("environment",)
#: Columns of EVALUATIONS_SCHEMA that tables written before evaluation draws were recorded lack (their rows: shared).
DRAW_COLUMNS = ("eval_draw",)
#: Columns of EVALUATIONS_SCHEMA that tables written before the step-budget protocol lack.
PROTOCOL_COLUMNS = ("observation", "train_generations", "train_sim_steps", "eval_sim_steps", "core_seconds",
                    "train_hit_wall_cap", "train_init", "train_val_metric", "train_init_val", "train_val",
                    "train_chosen_generation")
#: The schemas of results folders written with wall-clock training budgets (codesign 0.1.0 before the
#: step-budget protocol, e.g. ``results/redundancy-small-v1``): readable, kept for comparison.
LEGACY_EVALUATIONS_SCHEMA = pa.schema([f for f in EVALUATIONS_SCHEMA
                                       if f.name not in PROTOCOL_COLUMNS + CONTROLLER_COLUMNS + ENVIRONMENT_COLUMNS + DRAW_COLUMNS])
LEGACY_LEARNING_CURVES_SCHEMA = pa.schema([f for f in LEARNING_CURVES_SCHEMA
                                           if f.name not in ("policy", "val", "sim_steps", "controller")])
