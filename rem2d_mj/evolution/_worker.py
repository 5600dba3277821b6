"""The function evaluation backends run: a blueprint in, an evaluation result out.

Each worker process keeps one :class:`~rem2d_mj.Evaluator` per evaluation configuration, so its
MuJoCo data buffers are reused across evaluations (the one piece of per-process state).
"""

from __future__ import annotations

from functools import lru_cache

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.evaluation import EvalConfig, EvaluationResult, Evaluator

__all__ = ["evaluate_task"]


@lru_cache(maxsize=4)
def _evaluator(config: EvalConfig) -> Evaluator:
    return Evaluator(config)


def evaluate_task(task: tuple[EvalConfig, Blueprint]) -> EvaluationResult:
    """Evaluate ``task = (config, blueprint)`` with this process's evaluator for ``config``."""
    config, blueprint = task
    return _evaluator(config)(blueprint)
