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

With ``--where substeps`` the variant replaces the solref in the impact rule's sub-steps only, as
given (the normal step keeps the scene's): the sub-steps' own position feedback. ``--reverse``
evolves in each world instead (rem2d-mj's EA, Table 1, population 100, generations 0-20, seeds
1..N of every encoding) and scores every generation's best in the original (its fitness against
rem2d-mj's, per encoding).

Usage: python scripts/feedback_sweep.py [--target contacts|limits] [--where everywhere|substeps]
       [--elites FILE ...] K,B [K,B ...]
       python scripts/feedback_sweep.py --reverse [--seeds N] --original DIR --original-python PY
       [--out DIR] [--where ...] K,B [K,B ...]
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


class _SubstepSolref:
    """``mujoco`` as :mod:`rem2d_mj.impacts` sees it, but in the impact rule's sub-steps (a timestep
    below ``control_dt``) ``mj_step`` sets ``rows``' ``geom_solref`` or ``jnt_solref`` (``field``)
    to ``solref`` (unscaled), and puts the model's own values back after; the normal step keeps them."""

    def __init__(self, solref: tuple[float, float], field: str, control_dt: float) -> None:
        self._solref, self._field, self._control_dt = solref, field, control_dt

    def __getattr__(self, name: str) -> Any:
        return getattr(mujoco, name)

    def mj_step(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        if self._control_dt / m.opt.timestep <= 1.0 + 1e-9:
            mujoco.mj_step(m, d, nstep)
            return
        values = getattr(m, self._field)
        rows = _rows(m, self._field)
        saved = values.copy()
        values[rows] = self._solref
        try:
            mujoco.mj_step(m, d, nstep)
        finally:
            values[:] = saved


def _rows(model: mujoco.MjModel, field: str) -> np.ndarray:
    """The rows of ``field`` (``geom_solref``: collidable geoms; ``jnt_solref``: limited hinges)."""
    if field == "geom_solref":
        return (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) & (model.jnt_limited == 1)


@contextmanager
def substep_solref(
    solref: tuple[float, float], target: str = "contacts", control_dt: float = CONTROL_DT
) -> Iterator[None]:
    """Within the block, the impact rule's sub-steps take ``target``'s ``solref`` (direct form,
    unscaled) instead of the model's; evaluations inside take the Python loop (see below)."""
    with _stepping_through(_SubstepSolref(solref, _FIELD[target], control_dt)):
        yield


_FIELD = {"contacts": "geom_solref", "limits": "jnt_solref"}


@contextmanager
def scaled_substeps(control_dt: float = CONTROL_DT) -> Iterator[None]:
    """Within the block, the impact rule's sub-steps scale direct-form solrefs (see above)."""
    with _stepping_through(_ScaledSubsteps(control_dt)):
        yield


@contextmanager
def _stepping_through(proxy: Any) -> Iterator[None]:
    """:mod:`rem2d_mj.impacts` steps through ``proxy`` (its ``mujoco``) within the block.

    The change sits in the Python stepper's calls, so evaluations inside take the Python loop
    (the C loop, :mod:`rem2d_mj._c_loop`, steps without it).
    """
    module: ModuleType = impacts.mujoco
    impacts.mujoco = proxy
    try:
        with _c_loop.disabled():
            yield
    finally:
        impacts.mujoco = module


def score(
    blueprint: Blueprint, target: str = "contacts", solref: tuple[float, float] | None = None,
    where: str = "everywhere",
) -> float:
    """rem2d-mj's fitness of ``blueprint`` with ``target``'s solref set to ``solref`` (``None``: as
    is) ``everywhere`` (scaled in the sub-steps) or in the impact rule's ``substeps`` only."""
    prepared = prepare(blueprint)
    model = prepared.model
    config = SimConfig()
    with world(model, target, solref, where):
        trajectory = simulate(model, mujoco.MjData(model), prepared.targets, config)
    return fitness(trajectory, config)


@contextmanager
def world(
    model: mujoco.MjModel | None, target: str, solref: tuple[float, float] | None, where: str
) -> Iterator[None]:
    """The variant's world around evaluations: ``everywhere`` writes ``solref`` into ``model`` (a
    ``None`` model: into every model rem2d-mj's evaluations run, for evolving in it) and scales it
    in the sub-steps; ``substeps`` changes it in the sub-steps only; ``solref`` ``None``: as is."""
    if solref is None:
        with scaled_substeps():
            yield
        return
    if where == "substeps":
        with substep_solref(solref, target):
            yield
        return
    field = _FIELD[target]
    if model is not None:
        getattr(model, field)[_rows(model, field)] = solref
        with scaled_substeps():
            yield
        return
    import rem2d_mj.evaluation as evaluation  # every evaluation's model, as it is run

    real_run = evaluation.run

    def run(prepared: Any, data: Any, config: Any, **kw: Any) -> Any:
        m = prepared.model
        getattr(m, field)[_rows(m, field)] = solref
        return real_run(prepared, data, config, **kw)

    evaluation.run = run  # type: ignore[assignment]
    try:
        with scaled_substeps():
            yield
    finally:
        evaluation.run = real_run  # type: ignore[assignment]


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
    parser.add_argument("--where", choices=("everywhere", "substeps"), default="everywhere",
                        help="the variant everywhere (scaled in the sub-steps) or in the impact rule's "
                             "sub-steps only (as given; the normal step keeps the scene's)")
    parser.add_argument("--elites", nargs="+", default=[str(DEFAULT_ELITES)],
                        help="JSON-lines files of creatures with 'blueprint', 'fitness' and 'encoding'")
    parser.add_argument("--reverse", action="store_true",
                        help="instead: evolve in each world (now and every variant) and score every "
                             "generation's best in the original (needs --original, --original-python)")
    parser.add_argument("--seeds", type=int, default=10, help="--reverse: seeds 1..N per encoding")
    parser.add_argument("--original", help="--reverse: the original's ModularER_2D folder")
    parser.add_argument("--original-python", help="--reverse: the original's interpreter")
    parser.add_argument("--out", default="runs/feedback_sweep", help="--reverse: the run directories")
    args = parser.parse_args(argv)
    worlds = [("now", None)] + [(f"k {k:g}, b {b:g}", (-k, -b)) for k, b in args.variants]
    if args.reverse:
        return reverse(worlds, args)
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
    for name, solref in worlds:
        fitnesses = np.array([score(bp, args.target, solref, args.where) for bp in blueprints])
        print(f"{name:>16}: {summary(reference, fitnesses, encodings)}", flush=True)
    return 0


def reverse(worlds: list[tuple[str, tuple[float, float] | None]], args: argparse.Namespace) -> int:
    """Per world: rem2d-mj's EA (Table 1, population 100, generations 0-20) for every encoding and
    seed 1..``--seeds`` evolving in it, every generation's best scored in the original; the
    original's fitness against rem2d-mj's, as the forward lines (run directories are resumed)."""
    if not (args.original and args.original_python):
        print("feedback_sweep: --reverse needs the original (--original DIR --original-python PY)",
              file=sys.stderr)
        return 2
    from transfer_check import Original, evolve_in_rem2d  # scripts/ is on sys.path as a script

    original = Original(args.original, args.original_python)
    for name, solref in worlds:
        label = "now" if solref is None else f"k{-solref[0]:g}_b{-solref[1]:g}_{args.where}"
        rows = []
        with world(None, args.target, solref, args.where):
            for encoding in ENCODINGS:
                for seed in range(1, args.seeds + 1):
                    where = Path(args.out) / args.target / label / f"{encoding}_s{seed}"
                    rows += [(encoding, e) for e in evolve_in_rem2d(encoding, seed, 20, 100, where)]
        there = np.array(original.score([e["blueprint"] for _, e in rows]))
        here = np.array([e["fitness"] for _, e in rows])
        encodings = np.array([encoding for encoding, _ in rows])
        print(f"{name:>16}: {summary(here, there, encodings)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
