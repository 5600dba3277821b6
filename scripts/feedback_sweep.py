"""The contacts' or the joint limits' position feedback, swept (a study: docs/fidelity.md).

rem2d-mj's contacts and joint limits are hard constraints whose reference acceleration is
``-b v - k r`` (``r`` the violation, ``v`` its speed). The scene sets them as ``solref="1e-6 1"``,
which MuJoCo's safety rule raises to a time constant of two steps: b = 50 /s and k = 625 /s² at
the 0.02 s step, and 4 and 16 times that in the impact rule's quarter-step sub-steps. Box2D stops
a contact's approach in its velocity solver and corrects the penetration in a separate position
step that gives the bodies no speed; a weaker ``k`` is the closest a velocity-level solver comes.

This script scores creatures with the contacts' (``--target contacts``) or the hinge limits'
(``--target limits``) ``solref`` set in MuJoCo's direct form ``(-k, -b)``, scaled by the impact
rule's sub-steps as the safety rule scales the scene's own values (k by 16, b by 4; without that
scaling the variant k 625 / b 50 is not the scene's world), and prints their forward transfer
against the fitness stored with them (the original's, in ``tests/data/original_elites.jsonl``):
rank correlation and the share keeping 80 % of it, over all and per encoding. The first line,
``now``, is rem2d-mj as it is (bit for bit its recorded fitness).

Usage: python scripts/feedback_sweep.py [--target contacts|limits] [--elites FILE ...] K,B [K,B ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Any

import mujoco
import numpy as np
from scipy.stats import spearmanr

import rem2d_mj.impacts as impacts
from rem2d_mj import Blueprint, _c_loop
from rem2d_mj.controller import CONTROL_DT
from rem2d_mj.evaluation import prepare
from rem2d_mj.fitness import fitness
from rem2d_mj.simulation import SimConfig, simulate

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ELITES = ROOT / "tests" / "data" / "original_elites.jsonl"
ENCODINGS = ("direct", "lsystem", "cppn", "ce")


class _ScaledSubsteps:
    """``mujoco`` as :mod:`rem2d_mj.impacts` sees it, but ``mj_step`` scales direct-form solrefs.

    While the model's timestep is below ``control_dt`` (the impact rule's sub-steps), every
    negative (direct-form) ``geom_solref`` and ``jnt_solref`` is scaled by ``(s**2, s)``, ``s`` the
    step's ratio to ``control_dt``, and put back after.
    """

    def __init__(self, control_dt: float) -> None:
        self._control_dt = control_dt

    def __getattr__(self, name: str) -> Any:
        return getattr(mujoco, name)

    def mj_step(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        s = self._control_dt / m.opt.timestep
        fields = [f for f in (m.geom_solref, m.jnt_solref) if (f[:, 0] < 0).any()]
        if s <= 1.0 + 1e-9 or not fields:
            mujoco.mj_step(m, d, nstep)
            return
        saved = [f.copy() for f in fields]
        for f in fields:
            direct = f[:, 0] < 0
            f[direct, 0] *= s * s
            f[direct, 1] *= s
        try:
            mujoco.mj_step(m, d, nstep)
        finally:
            for f, values in zip(fields, saved, strict=True):
                f[:] = values


@contextmanager
def scaled_substeps(control_dt: float = CONTROL_DT) -> Iterator[None]:
    """Within the block, the impact rule's sub-steps scale direct-form solrefs (see above).

    The scaling sits in the Python stepper's calls, so evaluations inside take the Python loop
    (the C loop, :mod:`rem2d_mj._c_loop`, steps without it).
    """
    module: ModuleType = impacts.mujoco
    impacts.mujoco = _ScaledSubsteps(control_dt)
    try:
        with _c_loop.disabled():
            yield
    finally:
        impacts.mujoco = module


def score(blueprint: Blueprint, target: str = "contacts", solref: tuple[float, float] | None = None) -> float:
    """rem2d-mj's fitness of ``blueprint`` with ``target``'s solref set to ``solref`` (``None``: as is)."""
    prepared = prepare(blueprint)
    model = prepared.model
    if solref is not None:
        if target == "contacts":
            rows = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
            model.geom_solref[rows] = solref
        else:
            rows = (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) & (model.jnt_limited == 1)
            model.jnt_solref[rows] = solref
    config = SimConfig()
    with scaled_substeps():
        trajectory = simulate(model, mujoco.MjData(model), prepared.targets, config)
    return fitness(trajectory, config)


def summary(reference: np.ndarray, fitnesses: np.ndarray, encodings: np.ndarray) -> str:
    """``all corr / keep`` and the same per encoding, as one line."""

    def cell(mask: np.ndarray) -> str:
        rho = spearmanr(reference[mask], fitnesses[mask]).statistic
        return f"{rho:.2f} / {np.mean(fitnesses[mask] >= 0.8 * reference[mask]) * 100:.0f} %"

    parts = [f"all {cell(np.ones(len(reference), dtype=bool))}"]
    parts += [f"{e} {cell(encodings == e)}" for e in ENCODINGS if (encodings == e).sum() > 2]
    return "  ".join(parts) + f"  (mean {fitnesses.mean():.2f} m)"


def _variant(text: str) -> tuple[float, float]:
    try:
        k, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K,B (stiffness, damping), got {text!r}") from None
    if k < 0 or b <= 0:
        raise argparse.ArgumentTypeError(f"expected K >= 0 and B > 0, got {text!r}")
    return k, b


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("variants", nargs="*", type=_variant, metavar="K,B")
    parser.add_argument("--target", choices=("contacts", "limits"), default="contacts")
    parser.add_argument("--elites", nargs="+", default=[str(DEFAULT_ELITES)],
                        help="JSON-lines files of creatures with 'blueprint', 'fitness' and 'encoding'")
    args = parser.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for path in args.elites:
        try:
            with open(path, encoding="utf-8") as f:
                rows += [json.loads(line) for line in f if line.strip()]
        except (OSError, json.JSONDecodeError) as error:
            print(f"feedback_sweep: cannot read {path}: {error}", file=sys.stderr)
            return 2
    blueprints = [Blueprint.from_dict(r["blueprint"]) for r in rows]
    reference = np.array([r["fitness"] for r in rows])
    encodings = np.array([r["encoding"] for r in rows])
    for name, solref in [("now", None)] + [(f"k {k:g}, b {b:g}", (-k, -b)) for k, b in args.variants]:
        fitnesses = np.array([score(bp, args.target, solref) for bp in blueprints])
        print(f"{name:>16}: {summary(reference, fitnesses, encodings)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
