#!/usr/bin/env python
"""Drive the original gym_rem2D (Box2D) from rem2d-mj blueprints, and run its EA.

This is rem2d-mj's own code; it only *calls* the original's public pieces (its ``REM2D_main``
module, its module classes, controller, tree and encodings). It runs under the original's own
Python environment (see shared/reference/running_the_original.md) and must not import rem2d_mj.

Usage (from anywhere)::

    ORIG=path/to/gym_rem2D/ModularER_2D      # the original checkout (running_the_original.md)
    path/to/its/venv/bin/python scripts/original_driver.py --original-dir $ORIG \
        evaluate --in blueprints.jsonl --out results.jsonl [--trajectory] [--workers N] \
                 [--substeps K] [--velocity-iterations N] [--position-iterations N]
                 [--no-continuous] [--no-warm-starting]
    path/to/its/venv/bin/python scripts/original_driver.py --original-dir $ORIG \
        evolve --encoding direct --generations 20 --population 100 --seed 1 --workers 1 --out DIR \
               [--substeps K]
    path/to/its/venv/bin/python scripts/original_driver.py --original-dir $ORIG \
        develop [--encodings direct lsystem cppn ce] [--n 50] [--mutations 3] [--repeats 3]

``evaluate``: one rem2d-mj blueprint JSON object per input line; one result line per input:
``{"fitness", "steps"}`` and, with ``--trajectory``, the root's x / y / angle and every built
joint's angle after each step, the blueprint indices that got a body (``built``), the build pose
of each built body (``initial_pose``: [index, x, y, angle]) and ``fitness_loop`` (the fitness of
this driver's own step loop, which must equal the original's ``evaluate``).

``evaluate`` prints ``evaluated N blueprints in T s (evaluations alone E s)``: E is the sum of
the original's own ``evaluate`` calls (its build and simulation), without this driver's JSON and
tree conversion; each result line carries its own ``seconds``.

``develop``: the time of the original's own genome-to-tree step (``genome.create``), which
``evaluate`` does not run (its individuals carry a fixed tree), on random genomes of its EA
mutated as rem2d-mj's benchmark mutates its own; one JSON line, ms per create per encoding.

``evolve``: the original's generational EA (tournament of 4 over the whole population, deep copy,
every child mutated with the original's own mutation operators, no elitism, no crossover) with the
paper's Table 1 rates (``--substeps K``: in the original with every Box2D step split in K, a
numerical study of the original's own world). Writes ``elites.jsonl`` (best of every generation
as a rem2d-mj blueprint) and ``log.csv``.

Conversion conventions (original tree <-> rem2d-mj blueprint):
* site by the sign s = enum value[0] of the parent's connection site: -1 left, 0 top, +1 right
  (the disc's enum *names* are reversed with respect to the box's, the signs are not);
* frequency: original rad per 0.02 s step = rem2d-mj rad/s x 0.02 (the reverse picks the double
  whose division by 0.02 gives back the stored value, so the round trip is bit-exact);
* nodes in the tree's own (pre-)order, parent indices remapped, every node kept;
* template = the node's module type (the CPPN/CE root's -1 is written as null, read back as 0:
  it only picks a colour);
* a rectangle's width/height outside [0.5, 1] (the original's unclamped 0.2 x 0.8 default, found
  in Direct-encoding children added by mutation) is clamped and counted; any other out-of-range
  value is clamped too and counted per field.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import random
import statistics
import sys
import time

FREQ_STEP = 0.02  # s: the original's control step; its frequency is rad per step

# Table 1 of the paper: (controller mutation rate, morphological mutation rate)
TABLE1_RATES = {
    "direct": (0.32, 0.16),
    "lsystem": (0.16, 0.04),
    "cppn": (0.02, 0.02),
    "ce": (0.08, 0.08),
}
SIGMA = 0.2
MAX_DEPTH = 7  # the original's max_depth: 7 expansions below the root = 8 levels
MAX_SIZE = 20

# rem2d-mj's parameter ranges (README, "Blueprints")
RANGES = {
    "rectangle": {"width": (0.5, 1.0), "height": (0.5, 1.0), "angle": (0.0, math.pi)},
    "disc": {"radius": (0.25, 0.5), "angle": (math.pi / 4, 2 * math.pi)},
    "controller": {
        "amplitude": (0.0, 1.0),
        "phase": (-1.0, 1.0),
        "frequency": (-5.0, 5.0),
        "offset": (-math.pi, math.pi),
    },
}

R = None  # the original's REM2D_main, once set up
_STEPS = [0]  # env.step calls since the last reset of the counter


# --------------------------------------------------------------------------- setup


def setup_original(original_dir: str):
    """Import the original headless from ``original_dir`` (its ModularER_2D folder)."""
    global R
    if R is not None:
        return R
    original_dir = os.path.abspath(original_dir)
    os.environ["MPLBACKEND"] = "Agg"
    sys.path.insert(0, original_dir)
    os.chdir(original_dir)
    # its getEnv() parses sys.argv with argparse: leave only the program name
    del sys.argv[1:]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # "cached" variant: one shared colormap object per name, as matplotlib 3.3.4 behaved
    if not getattr(plt.get_cmap, "_rem2d_cached", False):
        fresh = plt.get_cmap
        cache: dict = {}

        def get_cmap(name=None, lut=None):
            key = (name, lut)
            if key not in cache:
                cache[key] = fresh(name, lut)
            return cache[key]

        get_cmap._rem2d_cached = True  # type: ignore[attr-defined]
        plt.get_cmap = get_cmap
    import REM2D_main

    R = REM2D_main
    return R


def patch_box2d_step(
    substeps: int = 1,
    velocity_iterations: int | None = None,
    position_iterations: int | None = None,
    continuous: bool = True,
    warm_starting: bool = True,
) -> None:
    """Numerical studies of the original itself: split every Box2D world step in ``substeps``
    equal parts (the motor speeds are set once per control step, as always), run its velocity
    solver for ``velocity_iterations`` instead of the original's 180 or its position solver for at
    most ``position_iterations`` instead of 60, and/or switch off Box2D's continuous collision
    (``continuous=False``: no time-of-impact sub-steps) or its warm starting. The defaults leave
    Box2D as it is.
    """
    if (substeps <= 1 and velocity_iterations is None and position_iterations is None
            and continuous and warm_starting):
        return
    import Box2D

    world = Box2D.b2World
    step = getattr(world, "_rem2d_plain_step", world.Step)

    def patched(self, dt, vel_iterations, pos_iterations):
        self.continuousPhysics = continuous
        self.warmStarting = warm_starting
        v_it = velocity_iterations if velocity_iterations is not None else vel_iterations
        p_it = position_iterations if position_iterations is not None else pos_iterations
        for _ in range(max(1, substeps)):
            step(self, dt / max(1, substeps), v_it, p_it)

    world._rem2d_plain_step = step
    world.Step = patched


_NUDGE = [0.0]  # m: every built body moved this far right after the robot is built (--nudge)


def counting_env():
    """The original's singleton env, its step wrapped to count calls (behaviour unchanged), and its
    reset to move the built robot by ``_NUDGE`` (0: unchanged)."""
    env = R.getEnv()
    if not getattr(env, "_rem2d_counting", False):
        inner = env.step
        inner_reset = env.reset

        def step(action):
            _STEPS[0] += 1
            return inner(action)

        def reset(*args, **kwargs):
            out = inner_reset(*args, **kwargs)
            if _NUDGE[0]:
                for body in env.unwrapped.robot.components:
                    x, y = body.position
                    body.position = (x + _NUDGE[0], y)
            return out

        env.step = step
        env.reset = reset
        env._rem2d_counting = True
    return env


# --------------------------------------------------------------------------- blueprint -> tree


def _freq_to_original(w: float) -> float:
    """rad/s -> rad per step, choosing the double f with f / 0.02 == w when one is adjacent."""
    f = w * FREQ_STEP
    if f / FREQ_STEP == w:
        return f
    for cand in (math.nextafter(f, math.inf), math.nextafter(f, -math.inf)):
        if cand / FREQ_STEP == w:
            return cand
    return f


def blueprint_to_tree(bp: dict):
    """A rem2d-mj blueprint dict -> the original's Tree (nodes in blueprint order)."""
    import Tree
    from Controller import m_controller
    from gym_rem2D.morph import circular_module, simple_module

    if bp.get("format") != "rem2d-mj/blueprint":
        raise ValueError(f"not a rem2d-mj blueprint: format {bp.get('format')!r}")
    module_list = R.get_module_list()
    tree = Tree.Tree(module_list)
    kinds = []
    sign_of_site = {"left": -1.0, "top": 0.0, "right": 1.0}
    for i, n in enumerate(bp["nodes"]):
        m = n["module"]
        if m["type"] == "rectangle":
            mod = simple_module.Standard2D()
            mod.width, mod.height, mod.angle = float(m["width"]), float(m["height"]), float(m["angle"])
            kinds.append(simple_module.Connection)
        elif m["type"] == "disc":
            mod = circular_module.Circular2D()
            mod.radius, mod.angle = float(m["radius"]), float(m["angle"])
            kinds.append(circular_module.Connection)
        else:
            raise ValueError(f"nodes[{i}].module.type: {m['type']!r}")
        c = n.get("controller", {})
        ctrl = m_controller.Controller()
        ctrl.amplitude = float(c.get("amplitude", 0.0))
        ctrl.phase = float(c.get("phase", 0.0))
        ctrl.frequency = _freq_to_original(float(c.get("frequency", 0.0)))
        ctrl.offset = float(c.get("offset", 0.0))
        ctrl.i_state = 0
        mod.controller = ctrl
        parent = n.get("parent")
        if parent is None:
            if i != 0:
                raise ValueError(f"nodes[{i}]: only the root may lack a parent")
            p_index, site = -1, None
        else:
            if not 0 <= parent < i:
                raise ValueError(f"nodes[{i}].parent {parent} is not an earlier node")
            want = sign_of_site[n["site"]]
            # pick the member of the *parent's* site enum by the sign of its turn
            site = next(s for s in kinds[parent] if s.value[0] == want)
            p_index = parent
        template = n.get("template")
        node = Tree.Node(
            i, p_index, 0 if template is None or template < 0 else int(template), site, ctrl, module_=mod
        )
        tree.nodes.append(node)
    return tree, module_list


class FixedGenome:
    """Stands in for an encoding: create() returns a fixed tree."""

    def __init__(self, tree, module_list):
        self.tree = tree
        self.moduleList = module_list

    def create(self, treedepth):
        return self.tree


class FixedIndividual:
    def __init__(self, tree, module_list):
        self.genome = FixedGenome(tree, module_list)
        self.tree_depth = MAX_DEPTH
        self.fitness = 0


# --------------------------------------------------------------------------- tree -> blueprint


def _clamp(value, lo, hi, key, counts):
    if value < lo or value > hi:
        counts[key] = counts.get(key, 0) + 1
        return min(max(value, lo), hi)
    return value


def tree_to_blueprint(tree, *, clamp: bool = True):
    """The original's Tree -> (rem2d-mj blueprint dict, clamped node count, per-field counts)."""
    nodes = tree.getNodes()
    pos_of = {}
    out = []
    depth = []
    field_counts: dict = {}
    clamped_nodes = 0
    for k, n in enumerate(nodes):
        if n.index in pos_of:
            raise ValueError(f"duplicate node index {n.index} in the original's tree")
        pos_of[n.index] = k
        mod = n.module_
        counts: dict = {}
        if mod.type == "SIMPLE":
            rng = RANGES["rectangle"]
            vals = {"width": float(mod.width), "height": float(mod.height), "angle": float(mod.angle)}
            module = {"type": "rectangle"}
        elif mod.type == "CIRCLE":
            rng = RANGES["disc"]
            vals = {"radius": float(mod.radius), "angle": float(mod.angle)}
            module = {"type": "disc"}
        else:
            raise ValueError(f"unknown module type {mod.type!r}")
        for key, v in vals.items():
            module[key] = _clamp(v, *rng[key], f"module.{key}", counts) if clamp else v
        ctrl = n.controller
        cvals = {
            "amplitude": float(ctrl.amplitude),
            "phase": float(ctrl.phase),
            "frequency": float(ctrl.frequency) / FREQ_STEP,
            "offset": float(ctrl.offset),
        }
        controller = {}
        for key, v in cvals.items():
            lo, hi = RANGES["controller"][key]
            controller[key] = _clamp(v, lo, hi, f"controller.{key}", counts) if clamp else v
        if counts:
            clamped_nodes += 1
            for key, c in counts.items():
                field_counts[key] = field_counts.get(key, 0) + c
        if n.parent == -1 or n.parent is None:
            if k != 0:
                raise ValueError("a second root in the original's tree")
            parent, site = None, None
            depth.append(1)
        else:
            if n.parent not in pos_of:
                raise ValueError(f"node {n.index}: parent {n.parent} does not precede it")
            parent = pos_of[n.parent]
            s = n.parent_connection_coordinates.value[0]
            site = {-1.0: "left", 0.0: "top", 1.0: "right"}[float(s)]
            depth.append(depth[parent] + 1)
        template = None if n.type is None or int(n.type) < 0 else int(n.type)
        out.append(
            {"parent": parent, "site": site, "template": template, "module": module, "controller": controller}
        )
    bp = {
        "format": "rem2d-mj/blueprint",
        "version": 1,
        "limits": {"max_depth": max(8, max(depth)), "max_modules": max(20, len(out))},
        "nodes": out,
    }
    return bp, clamped_nodes, field_counts


# --------------------------------------------------------------------------- evaluation


def evaluate_individual(ind, depth=MAX_DEPTH):
    """The original's REM2D_main.evaluate (seed 4, 10,000 steps, wall, bonus); + step count."""
    counting_env()
    _STEPS[0] = 0
    fitness = R.evaluate(ind, HEADLESS=True, TREE_DEPTH=depth)
    return float(fitness), _STEPS[0]


def trajectory_loop(tree, module_list, EVALUATION_STEPS=10000, ENV_LENGTH=100):
    """Our own copy of the original's evaluate loop, recording the trajectory."""
    import numpy as np

    env = counting_env()
    env.seed(4)
    env.reset(tree=tree, module_list=module_list)
    u = env.unwrapped
    built = [k for k, n in enumerate(u.tree_morphology.nodes) if n.expressed and n.component is not None]
    initial = []
    for k in built:
        b = u.tree_morphology.nodes[k].component[0]
        initial.append([k, float(b.position[0]), float(b.position[1]), float(b.angle)])
    rx, ry, ra, ja = [], [], [], []
    fitness = 0
    steps = 0
    for i in range(EVALUATION_STEPS):
        action = np.ones_like(env.action_space.sample())
        _, reward, _, _ = env.step(action)
        steps += 1
        root = u.robot.components[0]
        rx.append(float(root.position[0]))
        ry.append(float(root.position[1]))
        ra.append(float(root.angle))
        ja.append([float(j.angle) for j in u.robot.joints])
        if reward < -10:
            break
        elif reward > ENV_LENGTH:
            reward += (EVALUATION_STEPS - i) / EVALUATION_STEPS
            fitness = reward
            break
        if reward > 0:
            fitness = reward
    return {
        "fitness_loop": float(fitness),
        "steps_loop": steps,
        "built": built,
        "initial_pose": initial,
        "root_x": rx,
        "root_y": ry,
        "root_angle": ra,
        "joint_angles": ja,
    }


def _evaluate_line(args):
    line, want_traj = args
    bp = json.loads(line)
    tree, module_list = blueprint_to_tree(bp)
    started = time.perf_counter()
    fitness, steps = evaluate_individual(FixedIndividual(tree, module_list))
    # the original's own evaluation alone: not this driver's JSON and tree conversion
    res = {"fitness": fitness, "steps": steps, "seconds": time.perf_counter() - started}
    if want_traj:
        tree2, module_list2 = blueprint_to_tree(bp)
        traj = trajectory_loop(tree2, module_list2)
        res["agree"] = traj["fitness_loop"] == fitness and traj["steps_loop"] == steps
        res.update(traj)
    return res


def _pool(workers):
    import multiprocessing

    return multiprocessing.get_context("fork").Pool(workers)


def cmd_evaluate(args):
    with open(args.input) as fh:
        lines = [ln for ln in fh if ln.strip()]
    setup_original(args.original_dir)
    patch_box2d_step(args.substeps, args.velocity_iterations, args.position_iterations,
                     not args.no_continuous, not args.no_warm_starting)
    _NUDGE[0] = args.nudge
    if args.no_recolour:
        import gym_rem2D.envs.Modular2DEnv as environment

        environment.COLOR_CONTROL = False
    jobs = [(ln, args.trajectory) for ln in lines]
    t0 = time.perf_counter()
    if args.workers > 1:
        with _pool(args.workers) as pool:
            results = pool.map(_evaluate_line, jobs, chunksize=1)
    else:
        results = [_evaluate_line(j) for j in jobs]
    dt = time.perf_counter() - t0
    with open(args.out, "w") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in results)
    bad = [i for i, r in enumerate(results) if r.get("agree") is False]
    alone = sum(r["seconds"] for r in results)
    print(
        f"evaluated {len(results)} blueprints in {dt:.2f} s (evaluations alone {alone:.4f} s)"
        + (f"; loop/evaluate disagree on {bad}" if bad else ""),
        file=sys.stderr,
    )
    return 1 if bad else 0


# --------------------------------------------------------------------------- evolution


def _evaluate_ind(ind):
    return evaluate_individual(ind)


def make_config(encoding, population, rates=None):
    from Experiments import configuration_maker

    ctrl, morph = rates or TABLE1_RATES[encoding]
    config = configuration_maker.create(mr=ctrl, mmr=morph, ms=SIGMA, enc=encoding)
    config["morphology"]["max_depth"] = str(MAX_DEPTH)
    config["morphology"]["max_size"] = str(MAX_SIZE)
    config["ea"]["batch_size"] = str(population)
    return config


def cmd_develop(args):
    """Time the original's own develop step (``genome.create``) on random genomes of its EA.

    Per encoding: ``--n`` individuals made as its EA makes its first generation
    (``Individual.random``), each mutated ``--mutations`` times at the Table 1 rates (the protocol
    of rem2d-mj's ``scripts/bench.py`` small set), then each genome's tree created ``--repeats``
    times. Prints one JSON object: milliseconds per ``create`` for each encoding.
    """
    import numpy as np

    setup_original(args.original_dir)
    out = {}
    for encoding in args.encodings:
        random.seed(args.seed)
        np.random.seed(args.seed)
        ctrl_rate, morph_rate = TABLE1_RATES[encoding]
        config = make_config(encoding, args.n)
        module_list = R.get_module_list()
        individuals = [R.Individual.random(module_list, config) for _ in range(args.n)]
        for ind in individuals:
            for _ in range(args.mutations):
                R.Individual.mutate(morph_rate, ctrl_rate, SIGMA, ind)
        seconds = 0.0
        for _ in range(args.repeats):
            for ind in individuals:
                started = time.perf_counter()
                ind.genome.create(ind.tree_depth)
                seconds += time.perf_counter() - started
        out[encoding] = 1e3 * seconds / (args.repeats * args.n)
    print(json.dumps({"ms_per_develop": out}))
    return 0


def _write_population(out, gen, population, fits, steps):
    """Every individual of generation ``gen`` as a rem2d-mj blueprint, with its fitness, one per line
    (``population/gen_XXXX.jsonl``, written to a temporary name and renamed into place). The caller
    saves and restores the random streams around this, as developing a tree may draw from them."""
    folder = os.path.join(out, "population")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"gen_{gen:04d}.jsonl")
    with open(path + ".tmp", "w") as fh:
        for ind, f, s in zip(population, fits, steps, strict=False):
            bp, clamped, _ = tree_to_blueprint(ind.genome.create(ind.tree_depth))
            fh.write(json.dumps({"fitness": f, "steps": s, "clamped": clamped, "blueprint": bp}) + "\n")
    os.replace(path + ".tmp", path)


def cmd_evolve(args):
    import numpy as np

    setup_original(args.original_dir)
    patch_box2d_step(args.substeps)
    from deap import tools

    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    ctrl_rate, morph_rate = TABLE1_RATES[args.encoding]
    if args.rates:
        ctrl_rate, morph_rate = args.rates
    config = make_config(args.encoding, args.population, (ctrl_rate, morph_rate))
    random.seed(args.seed)
    np.random.seed(args.seed)
    module_list = R.get_module_list()  # one shared list, as run2D does
    population = [R.Individual.random(module_list, config) for _ in range(args.population)]
    elites_path = os.path.join(out, "elites.jsonl")
    log_path = os.path.join(out, "log.csv")
    open(elites_path, "w").close()
    with open(log_path, "w", newline="") as fh:
        csv.writer(fh).writerow(["generation", "best", "mean", "median", "mean_steps", "seconds"])
    with open(os.path.join(out, "settings.json"), "w") as fh:
        json.dump(
            {
                "encoding": args.encoding,
                "seed": args.seed,
                "population": args.population,
                "generations": args.generations,
                "sigma": SIGMA,
                "controller_rate": ctrl_rate,
                "morphological_rate": morph_rate,
                "max_depth": MAX_DEPTH,
                "max_size": MAX_SIZE,
                "tournsize": 4,
                "workers": args.workers,
                "get_cmap": "cached",
                "population_every": args.population_every,
            },
            fh,
            indent=1,
        )

    pool = _pool(args.workers)
    try:
        for gen in range(args.generations + 1):
            t0 = time.perf_counter()
            if gen > 0:
                offspring = tools.selTournament(population, len(population), tournsize=4)
                offspring = [copy.deepcopy(o) for o in offspring]
                for o in offspring:
                    R.Individual.mutate(morph_rate, ctrl_rate, SIGMA, o)
                    o.fitness = 0
                population = offspring
            results = pool.map(
                _evaluate_ind, population, chunksize=max(1, math.ceil(len(population) / args.workers))
            )
            for ind, (f, _) in zip(population, results, strict=False):
                ind.fitness = f
            dt = time.perf_counter() - t0
            fits = [f for f, _ in results]
            steps = [s for _, s in results]
            best_i = max(range(len(fits)), key=lambda i: (fits[i], -i))
            best = population[best_i]
            # develop the best's tree without disturbing the EA's random streams
            state, np_state = random.getstate(), np.random.get_state()
            tree = best.genome.create(best.tree_depth)
            bp, clamped, field_counts = tree_to_blueprint(tree)
            line = {
                "generation": gen,
                "encoding": args.encoding,
                "seed": args.seed,
                "fitness": fits[best_i],
                "steps": steps[best_i],
                "clamped": clamped,
                "blueprint": bp,
            }
            if clamped:
                line["clamped_fields"] = field_counts
                line["blueprint_unclamped"] = tree_to_blueprint(tree, clamp=False)[0]
            if args.population_every and (gen % args.population_every == 0 or gen == args.generations):
                _write_population(out, gen, population, fits, steps)
            random.setstate(state)
            np.random.set_state(np_state)
            with open(elites_path, "a") as fh:
                fh.write(json.dumps(line) + "\n")
            with open(log_path, "a", newline="") as fh:
                csv.writer(fh).writerow(
                    [
                        gen,
                        fits[best_i],
                        statistics.fmean(fits),
                        statistics.median(fits),
                        statistics.fmean(steps),
                        f"{dt:.3f}",
                    ]
                )
            print(
                f"[{args.encoding} s{args.seed}] gen {gen}: best {fits[best_i]:.4f} "
                f"mean {statistics.fmean(fits):.4f} steps {statistics.fmean(steps):.1f} "
                f"({dt:.2f} s){' clamped ' + str(clamped) if clamped else ''}",
                flush=True,
            )
    finally:
        pool.close()
        pool.join()
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--original-dir", required=True, help="the original's ModularER_2D folder")
    sub = ap.add_subparsers(dest="cmd", required=True)
    ev = sub.add_parser("evaluate", help="evaluate rem2d-mj blueprints in the original")
    ev.add_argument("--in", dest="input", required=True)
    ev.add_argument("--out", required=True)
    ev.add_argument("--trajectory", action="store_true")
    ev.add_argument("--workers", type=int, default=1)
    ev.add_argument(
        "--substeps", type=int, default=1,
        help="split each Box2D step into this many (a timestep study of the original)"
    )
    ev.add_argument(
        "--velocity-iterations", type=int, default=None,
        help="Box2D velocity iterations instead of the original's 180"
    )
    ev.add_argument(
        "--position-iterations", type=int, default=None,
        help="at most this many Box2D position iterations instead of the original's 60"
    )
    ev.add_argument("--no-continuous", action="store_true",
                    help="switch off Box2D's continuous collision (its time-of-impact sub-steps)")
    ev.add_argument("--no-warm-starting", action="store_true", help="switch off Box2D's warm starting")
    ev.add_argument("--nudge", type=float, default=0.0,
                    help="move every built body this many m right before the first step (how chaotic "
                         "the original's figures are)")
    ev.add_argument("--no-recolour", action="store_true",
                    help="switch off the per-step recolouring of the modules (COLOR_CONTROL = False: the "
                         "original's physics-plus-Python floor; the same fitness and steps)")
    dv = sub.add_parser("develop", help="time the original's genome-to-tree step (cmd_develop)")
    dv.add_argument("--encodings", nargs="+", choices=sorted(TABLE1_RATES), default=sorted(TABLE1_RATES))
    dv.add_argument("--n", type=int, default=50, help="random genomes per encoding (default 50)")
    dv.add_argument("--mutations", type=int, default=3, help="mutations of each (default 3)")
    dv.add_argument("--repeats", type=int, default=3, help="creates of each genome timed (default 3)")
    dv.add_argument("--seed", type=int, default=0)
    eo = sub.add_parser("evolve", help="run the original's EA with Table 1 settings")
    eo.add_argument("--encoding", choices=sorted(TABLE1_RATES), required=True)
    eo.add_argument("--generations", type=int, required=True)
    eo.add_argument("--population", type=int, required=True)
    eo.add_argument("--seed", type=int, required=True)
    eo.add_argument("--workers", type=int, default=1)
    eo.add_argument("--out", required=True)
    eo.add_argument("--substeps", type=int, default=1,
                    help="evolve in the original with every Box2D step split in K (a study)")
    eo.add_argument(
        "--rates",
        type=lambda t: tuple(float(x) for x in t.split(",")),
        default=None,
        metavar="CTRL,MORPH",
        help="controller and morphological mutation rates instead of Table 1's (a sweep cell)",
    )
    eo.add_argument(
        "--population-every",
        type=int,
        default=0,
        metavar="K",
        help="also write every individual of every K-th generation (and the last) as blueprints",
    )
    args = ap.parse_args(argv)
    # paths given relative to where we were started
    for key in ("input", "out"):
        if getattr(args, key, None):
            setattr(args, key, os.path.abspath(getattr(args, key)))
    return {"evaluate": cmd_evaluate, "develop": cmd_develop, "evolve": cmd_evolve}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
