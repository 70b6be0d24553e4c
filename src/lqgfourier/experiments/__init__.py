"""Experiments built from runs: run specifications, sweeps, the battle, the learning curve."""

from .battle import (
    ATMOSPHERES,
    PRESETS,
    AtmosphereOutcome,
    BattleResult,
    BattleSizes,
    battle_predictors,
    run_battle,
)
from .curves import SweepCurve, sweep_curves
from .learning_curve import TrainingCurve, eof_training_curve
from .realistic import (
    REALISTIC,
    REALISTIC_PREDICTORS,
    PredictorEntry,
    RealisticOutcome,
    RealisticResult,
    RealisticSizes,
    realistic_predictors,
    run_realistic,
    running_ratio,
)
from .run import run_one, simulate_truth
from .spec import LAG_RANGE, LOOPS, METRICS, RunSpec, row_columns, run_key
from .study import STUDY_CODE_FACTS, STUDY_RESULTS
from .sweep import EXECUTORS, SweepResult, read_sweep_csv, run_sweep
from .sweep_config import SweepConfig, load_sweep_config, sweep_config_from_dict
from .telemetry_battle import (
    STUDY_TELEMETRY,
    TelemetryOutcome,
    run_telemetry_battle,
    telemetry_predictors,
)

__all__ = [
    "ATMOSPHERES",
    "EXECUTORS",
    "LAG_RANGE",
    "LOOPS",
    "METRICS",
    "PRESETS",
    "REALISTIC",
    "REALISTIC_PREDICTORS",
    "STUDY_CODE_FACTS",
    "STUDY_RESULTS",
    "STUDY_TELEMETRY",
    "AtmosphereOutcome",
    "BattleResult",
    "BattleSizes",
    "PredictorEntry",
    "RealisticOutcome",
    "RealisticResult",
    "RealisticSizes",
    "RunSpec",
    "SweepConfig",
    "SweepCurve",
    "SweepResult",
    "TelemetryOutcome",
    "TrainingCurve",
    "battle_predictors",
    "eof_training_curve",
    "load_sweep_config",
    "read_sweep_csv",
    "realistic_predictors",
    "row_columns",
    "run_battle",
    "run_key",
    "run_one",
    "run_realistic",
    "run_sweep",
    "run_telemetry_battle",
    "running_ratio",
    "simulate_truth",
    "sweep_config_from_dict",
    "sweep_curves",
    "telemetry_predictors",
]
