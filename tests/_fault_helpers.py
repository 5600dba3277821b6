"""Faulty evaluation functions for tests/test_robustness.py, which worker processes import by name."""

from __future__ import annotations

from typing import Any


def buggy_evaluate_task(task: tuple[Any, Any]) -> Any:
    """An evaluation with a bug: every call raises ``KeyError``."""
    config, blueprint = task
    return {"fitness": 1.0}[f"fitness of {len(blueprint)} modules"]
