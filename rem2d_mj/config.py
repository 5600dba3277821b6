"""Run configuration: one frozen dataclass per layer, composed into :class:`RunConfig`, read from TOML.

A run file has two top-level keys and up to seven tables; every key is optional and validated (an
unknown key or a bad value is a one-line :class:`~rem2d_mj.ConfigError` naming it)::

    encoding = "lsystem"        # direct | lsystem | cppn | ce
    seed = 0                    # the root seed of everything random in the run

    [ea]
    population = 100
    generations = 1000          # including the initial population (generation 0) ...
    # evaluations = 100000      # ... or a budget in evaluations (= generations x population)
    tournament_size = 4
    controller_rate = 0.16      # default: the encoding's Table 1 preset
    morphology_rate = 0.04
    sigma = 0.2
    elitism = 0                 # parents copied unchanged into the next generation
    plus_selection = false      # (mu + lambda) instead of generational (mu, lambda) replacement
    cache = true                # exact fitness cache: identical blueprints are not re-simulated
    # switch_to_direct = 200    # hybrid run: from this generation on, offspring use the direct
                                # encoding (seeded with the developed blueprints; Table 1 direct rates)
    lsystem_split_rate = 0.0    # L-System rule splitting per mutation (docs/beyond-the-paper.md)
    closed_loop = false         # evolve sensory feedback gains of the controllers (ditto)
    compat = ""                 # restore the original code's search behaviours: "original" (all) or
                                # switch names joined by commas (docs/replication.md); "" = none

    [limits]
    max_depth = 8               # levels (a lone root has depth 1)
    max_modules = 20

    [terrain]
    seed = 4
    mode = "legacy"             # legacy (the original's course) | modern
    roughness = 1.0

    [simulation]
    max_steps = 10000           # control steps
    # timestep = 0.01           # physics step (s); default: the scene template's

    [evaluation]
    backend = "process"         # serial | process | dask
    workers = 0                 # 0 = one per core
    scheduler = ""              # Dask scheduler address (backend = "dask"); "" = a local cluster
    timeout = 120.0             # s per evaluation before a worker counts as hung
    retries = 1
    tolerate_errors = 0         # evaluations that may raise an exception (a bug) before the run
                                # stops with its traceback; crashes, timeouts and numerical
                                # trouble are never errors: they score the failure fitness

    [store]
    save_every = 1              # write the whole population every k generations

    [qd]
    algorithm = "ea"            # ea (the paper's EA) | map-elites (see docs/map-elites.md)
    descriptors = "morphology"  # map-elites archive axes: morphology (x sum, y sum of the TED
                                # layout) | size (modules, leaves of the blueprint)
    # resolution = [20, 20]     # cells per axis; default: 20 x 20 (morphology),
                                # max_modules x max_modules (size)
    # bounds = [[-105.0, 105.0], [-100.0, 110.0]]
                                # [low, high] per axis; default: the descriptors' (see the docs)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from rem2d_mj.blueprint import DEFAULT_LIMITS, Limits
from rem2d_mj.encodings import ENCODING_NAMES, Compat, parse_compat
from rem2d_mj.errors import BlueprintError, ConfigError, render_location, suggest
from rem2d_mj.evaluation import EvalConfig
from rem2d_mj.inputs import read_text
from rem2d_mj.simulation import SimConfig
from rem2d_mj.terrain import MAX_SEED, TerrainConfig

__all__ = [
    "ALGORITHMS",
    "BACKENDS",
    "DESCRIPTORS",
    "EAConfig",
    "EvaluationConfig",
    "QDConfig",
    "RunConfig",
    "StoreConfig",
    "load_config",
    "resolve_config",
]

BACKENDS = ("serial", "process", "dask")
ALGORITHMS = ("ea", "map-elites")
DESCRIPTORS = ("morphology", "size")
N_DESCRIPTORS = 2  # every descriptor choice has two axes
MORPHOLOGY_RESOLUTION = (20, 20)  # MAP-Elites cells along x sum, y sum (docs/map-elites.md)
MORPHOLOGY_BOUNDS = ((-105.0, 105.0), (-100.0, 110.0))  # layout units (tree edges); see map_elites


def _int(where: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"config {where}: expected an int >= {minimum}, got {value!r}")
    return value


def _rate(where: str, value: Any, upper: float | None = 1.0) -> float:
    if (
        isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
        or value < 0 or (upper is not None and value > upper)
    ):
        bound = f"in [0, {upper:g}]" if upper is not None else ">= 0"
        raise ConfigError(f"config {where}: expected a number {bound}, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True, kw_only=True)
class EAConfig:
    """The evolutionary algorithm (paper, "Evolutionary Algorithm" and Table 1).

    ``controller_rate`` / ``morphology_rate`` left ``None`` take the encoding's Table 1 preset.
    ``lsystem_split_rate`` (the L-System's rule splitting; other encodings ignore it) and
    ``closed_loop`` (evolved feedback gains) go beyond the paper; their defaults are the paper's.
    ``compat`` names the original code's search behaviours to restore
    (:mod:`rem2d_mj.encodings.compat`; "" = none, "original" = all).
    """

    population: int = 100
    generations: int | None = None
    evaluations: int | None = None
    tournament_size: int = 4
    controller_rate: float | None = None
    morphology_rate: float | None = None
    sigma: float = 0.2
    elitism: int = 0
    plus_selection: bool = False
    cache: bool = True
    switch_to_direct: int | None = None
    lsystem_split_rate: float = 0.0
    closed_loop: bool = False
    compat: str = ""

    def __post_init__(self) -> None:
        _int("[ea] population", self.population, 2)
        try:  # canonical form: a profile name or the switches in their documented order
            object.__setattr__(self, "compat", parse_compat(self.compat).name)
        except ConfigError as exc:  # at ("compat",)
            raise ConfigError(f"config [ea] {render_location(exc.at)}: {exc.problem}") from None
        _rate("[ea] lsystem_split_rate", self.lsystem_split_rate)
        if self.switch_to_direct is not None:
            _int("[ea] switch_to_direct", self.switch_to_direct, 1)
        _int("[ea] tournament_size", self.tournament_size, 1)
        if self.generations is not None:
            _int("[ea] generations", self.generations, 1)
        if self.evaluations is not None:
            _int("[ea] evaluations", self.evaluations, 1)
        if self.generations is not None and self.evaluations is not None:
            raise ConfigError("config [ea]: give generations or evaluations, not both")
        for name in ("controller_rate", "morphology_rate"):
            if getattr(self, name) is not None:
                _rate(f"[ea] {name}", getattr(self, name))
        _rate("[ea] sigma", self.sigma, None)
        _int("[ea] elitism", self.elitism, 0)
        if self.elitism >= self.population:
            raise ConfigError(
                f"config [ea] elitism: {self.elitism} must be below the population {self.population}"
            )
        for name in ("plus_selection", "cache", "closed_loop"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"config [ea] {name}: expected true or false, got {getattr(self, name)!r}")

    @property
    def compat_switches(self) -> Compat:
        """``compat`` as switches."""
        return parse_compat(self.compat)

    @property
    def n_generations(self) -> int:
        """Generations to run, the initial population (generation 0) included (default 1000)."""
        if self.generations is not None:
            return self.generations
        if self.evaluations is not None:
            return max(1, self.evaluations // self.population)
        return 1000


@dataclass(frozen=True, slots=True, kw_only=True)
class EvaluationConfig:
    """Where evaluations run (see :mod:`rem2d_mj.parallel`)."""

    backend: str = "process"
    workers: int = 0
    scheduler: str = ""
    timeout: float = 120.0
    retries: int = 1
    tolerate_errors: int = 0

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(
                f"config [evaluation] backend: unknown backend "
                f"{self.backend!r}{suggest(str(self.backend), BACKENDS)}; "
                f"choose from {', '.join(BACKENDS)}"
            )
        _int("[evaluation] workers", self.workers, 0)
        if not isinstance(self.scheduler, str):
            raise ConfigError(
                f"config [evaluation] scheduler: expected an address string, got {self.scheduler!r}"
            )
        if self.scheduler and self.backend != "dask":
            raise ConfigError(
                "config [evaluation] scheduler: a scheduler address needs backend = \"dask\", "
                f"got {self.backend!r}"
            )
        if _rate("[evaluation] timeout", self.timeout, None) <= 0:
            raise ConfigError(f"config [evaluation] timeout: expected a number > 0, got {self.timeout!r}")
        _int("[evaluation] retries", self.retries, 0)
        _int("[evaluation] tolerate_errors", self.tolerate_errors, 0)


@dataclass(frozen=True, slots=True)
class StoreConfig:
    """What a run directory keeps."""

    save_every: int = 1

    def __post_init__(self) -> None:
        _int("[store] save_every", self.save_every, 1)


@dataclass(frozen=True, slots=True)
class QDConfig:
    """The optimiser: the paper's EA or MAP-Elites over a two-dimensional archive.

    ``descriptors``, ``resolution`` and ``bounds`` are used only by ``algorithm = "map-elites"``;
    ``resolution`` and ``bounds`` left ``None`` take the descriptors' defaults
    (:mod:`rem2d_mj.evolution.map_elites`). Lists are stored as tuples.
    """

    algorithm: str = "ea"
    descriptors: str = "morphology"
    resolution: tuple[int, int] | None = None
    bounds: tuple[tuple[float, float], tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        for name, choices in (("algorithm", ALGORITHMS), ("descriptors", DESCRIPTORS)):
            value = getattr(self, name)
            if value not in choices:
                raise ConfigError(
                    f"config [qd] {name}: unknown {name} {value!r}{suggest(str(value), choices)}; "
                    f"choose from {', '.join(choices)}"
                )
        if self.resolution is not None:
            object.__setattr__(self, "resolution", _resolution(self.resolution))
        if self.bounds is not None:
            object.__setattr__(self, "bounds", _bounds(self.bounds))

    def grid(self, limits: Limits) -> tuple[tuple[int, int], tuple[tuple[float, float], tuple[float, float]]]:
        """The archive's resolution and bounds: these, or the descriptors' defaults.

        ``morphology``: 20 x 20 cells over the layout sums; ``size``: one cell per module and leaf
        count from 1 to ``limits.max_modules`` on both axes (bounds ``[0.5, max_modules + 0.5]``).
        """
        if self.descriptors == "size":
            n = limits.max_modules
            resolution, bounds = (n, n), ((0.5, n + 0.5), (0.5, n + 0.5))
        else:
            resolution, bounds = MORPHOLOGY_RESOLUTION, MORPHOLOGY_BOUNDS
        return self.resolution or resolution, self.bounds or bounds


def _resolution(value: Any) -> tuple[int, int]:
    if isinstance(value, (list, tuple)) and len(value) == N_DESCRIPTORS:
        return (_int("[qd] resolution[0]", value[0], 1), _int("[qd] resolution[1]", value[1], 1))
    raise ConfigError(
        f"config [qd] resolution: expected a list of 2 ints >= 1 (cells per axis), got {value!r}"
    )


def _bounds(value: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    expected = "expected [[low, high], [low, high]] with finite low < high"
    if not isinstance(value, (list, tuple)) or len(value) != N_DESCRIPTORS:
        raise ConfigError(f"config [qd] bounds: {expected}, got {value!r}")
    pairs = []
    for axis, pair in enumerate(value):
        if not (
            isinstance(pair, (list, tuple))
            and len(pair) == 2
            and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair
            )
            and pair[0] < pair[1]
        ):
            raise ConfigError(f"config [qd] bounds[{axis}]: {expected}, got {pair!r}")
        pairs.append((float(pair[0]), float(pair[1])))
    return pairs[0], pairs[1]


@dataclass(frozen=True, slots=True, kw_only=True)
class RunConfig:
    """Everything that defines an evolution run."""

    encoding: str = "lsystem"
    seed: int = 0
    ea: EAConfig = field(default_factory=EAConfig)
    limits: Limits = DEFAULT_LIMITS
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    simulation: SimConfig = field(default_factory=SimConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    store: StoreConfig = field(default_factory=StoreConfig)
    qd: QDConfig = field(default_factory=QDConfig)

    def __post_init__(self) -> None:
        if self.encoding not in ENCODING_NAMES:
            raise ConfigError(
                f"config encoding: unknown encoding "
                f"{self.encoding!r}{suggest(str(self.encoding), ENCODING_NAMES)}; "
                f"choose from {', '.join(ENCODING_NAMES)}"
            )
        if _int("seed", self.seed, 0) > MAX_SEED:
            raise ConfigError(f"config seed: expected an int <= 2**64 - 1, got {self.seed}")
        if self.qd.algorithm == "map-elites":
            defaults = EAConfig()
            for name in _EA_ONLY:
                if getattr(self.ea, name) != getattr(defaults, name):
                    raise ConfigError(
                        f"config [ea] {name}: not used by [qd] algorithm = 'map-elites'; "
                        "remove it or use algorithm = 'ea'"
                    )

    @property
    def eval_config(self) -> EvalConfig:
        """The evaluation settings (terrain and simulation)."""
        return EvalConfig(terrain=self.terrain, simulation=self.simulation)

    def to_dict(self) -> dict[str, Any]:
        """A plain JSON-ready dict of every key; a value left to a default elsewhere is ``None``.

        Lists are lists (``resolution``, ``bounds``), so the dict equals its own JSON round trip.
        """

        def table(obj: Any) -> dict[str, Any]:
            return {k: _plain(v) for k, v in dataclasses.asdict(obj).items()}

        tables = {name: table(getattr(self, name)) for name in _TABLES}
        return {"encoding": self.encoding, "seed": self.seed, **tables}

    def to_toml(self) -> str:
        """TOML text that :func:`load_config` reads back to an equal config (``None`` keys left out)."""
        data = {
            key: {k: v for k, v in value.items() if v is not None} if isinstance(value, dict) else value
            for key, value in self.to_dict().items()
        }
        return tomli_w.dumps(data)

    def replace(self, **tables: object) -> RunConfig:
        """A copy with some keys changed: ``replace(ea={"population": 20}, seed=...)`` style."""
        return from_dict(_merge(self.to_dict(), tables))


_TABLES: dict[str, type] = {
    "ea": EAConfig,
    "limits": Limits,
    "terrain": TerrainConfig,
    "simulation": SimConfig,
    "evaluation": EvaluationConfig,
    "store": StoreConfig,
    "qd": QDConfig,
}
_TOP = {"encoding", "seed", *_TABLES}
# [ea] keys of the generational EA that MAP-Elites has no use for (it selects from its archive)
_EA_ONLY = ("tournament_size", "elitism", "plus_selection", "switch_to_direct")


def _plain(value: Any) -> Any:
    """``value`` with tuples turned into lists (as JSON and TOML give them back)."""
    return [_plain(v) for v in value] if isinstance(value, (list, tuple)) else value


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def from_dict(data: dict[str, Any], where: str = "config") -> RunConfig:
    """Build and validate a :class:`RunConfig` from a dict of tables."""
    for key in data:
        if key not in _TOP:
            raise ConfigError(f"{where}: unknown key {key!r}{suggest(str(key), _TOP)}")
    kwargs: dict[str, Any] = {}
    for key in ("encoding", "seed"):
        if key in data:
            kwargs[key] = data[key]
    for table, cls in _TABLES.items():
        raw = data.get(table, {})
        if not isinstance(raw, dict):
            raise ConfigError(f"{where} [{table}]: expected a table")
        names = {f.name for f in dataclasses.fields(cls)}
        for key in raw:
            if key not in names:
                raise ConfigError(f"{where} [{table}]: unknown key {key!r}{suggest(str(key), names)}")
        try:
            kwargs[table] = cls(**raw)
        except BlueprintError as exc:  # Limits reports as a blueprint error at ("limits", key)
            raise ConfigError(f"{where} [{table}] {exc.at[-1]}: {exc.problem}") from None
        except TypeError as exc:
            raise ConfigError(f"{where} [{table}]: {exc}") from None
    return RunConfig(**kwargs)


def resolve_config(config: RunConfig) -> RunConfig:
    """``config`` with every default spelled out: the configuration a run records in ``run.json``.

    The rates left ``None`` take the encoding's Table 1 preset, the budget becomes ``generations``
    (an ``evaluations`` budget is ``evaluations // population`` generations, at least 1; none is
    1000), ``[simulation] timestep`` the scene template's step, and a MAP-Elites run's grid the
    descriptors' defaults (:meth:`QDConfig.grid`). Values the run does not use stay ``None``
    (``switch_to_direct`` of a run that never switches, the grid of an EA run). Resolving a
    resolved config changes nothing, and the run is the same: each value is the one the default gave.

    Raises:
        ConfigError: an encoding without a Table 1 preset.
    """
    from rem2d_mj.evolution.presets import preset  # plain data; imported late (its package imports this)

    table1 = preset(config.encoding)
    ea = config.ea
    tables: dict[str, dict[str, Any]] = {
        "ea": {
            "controller_rate": table1.controller_rate if ea.controller_rate is None else ea.controller_rate,
            "morphology_rate": table1.morphology_rate if ea.morphology_rate is None else ea.morphology_rate,
            "generations": ea.n_generations,
            "evaluations": None,
        },
        "simulation": {"timestep": config.eval_config.resolved().simulation.timestep},
    }
    if config.qd.algorithm == "map-elites":
        resolution, bounds = config.qd.grid(config.limits)
        tables["qd"] = {"resolution": resolution, "bounds": bounds}
    return config.replace(**tables)


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML run file (a regular UTF-8 file of at most ``MAX_INPUT_BYTES``)."""
    text = read_text(path, error=ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML (nested too deeply)") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return from_dict(data, str(path))
