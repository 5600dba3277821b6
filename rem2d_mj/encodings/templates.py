"""Template modules and the variation operators every encoding shares.

Every genome carries a list of 8 template modules (indices 0–3 rectangles, 4–7 discs), each with
a shape and a sine controller, as in the paper. Shape and controller mutation follow the original
code's HEAD behaviour with its doubling bug fixed: each gene is hit with its rate and perturbed by
``x + N(0, sigma * scale)``, then clipped (the original added ``N(x, sigma)``).

| gene | scale |
|---|---|
| width, height, radius | 1 m |
| side-site angle | pi rad |
| amplitude, phase, offset | 1 rad |
| frequency | 5 rad/s (the original's 0.1 rad/step x 50 steps/s) |
| feedback gains (closed loop only) | 1 |

The controller offset is kept within ``+-angle/2`` of the owning module's side-site angle (and the
global +-pi), as the original's clamp does.

Closed loop (beyond the paper): with ``feedback=True`` random controllers also draw their three
feedback gains uniformly in ``GAIN_RANGE`` and controller mutation perturbs them like the sine
genes, after them. With ``feedback=False`` (the default) no gain is drawn or perturbed, so the
random streams are exactly the paper's, and existing gains are kept as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from rem2d_mj.controller import AMPLITUDE_RANGE, FREQUENCY_RANGE, GAIN_RANGE, PHASE_RANGE, SineController
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.errors import ConfigError, GenomeError
from rem2d_mj.modules import (
    DISC_ANGLE_RANGE,
    DISC_RADIUS_RANGE,
    RECT_ANGLE_RANGE,
    RECT_SIZE_RANGE,
    Disc,
    Module,
    Rectangle,
)

__all__ = [
    "MutationRates",
    "N_TEMPLATES",
    "Template",
    "check_offset",
    "max_offset",
    "mutate_controller",
    "mutate_module",
    "mutate_template",
    "mutate_templates",
    "original_templates",
    "TemplateSource",
    "random_controller",
    "random_module",
    "random_templates",
    "template_kind",
]

N_TEMPLATES = 8  # 4 rectangles then 4 discs
FREQUENCY_SCALE = 5.0  # rad/s per unit sigma (the original's 0.1 * sigma rad per 0.02 s step)
GAIN_SCALE = 1.0  # feedback gain per unit sigma (half the gain range per unit)


@dataclass(frozen=True, slots=True)
class MutationRates:
    """The paper's three mutation parameters: controller rate, morphological rate and sigma."""

    controller: float
    morphology: float
    sigma: float = 0.2

    def __post_init__(self) -> None:
        for name in ("controller", "morphology", "sigma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"mutation rates.{name}: expected a number, got {value!r}")
            if value < 0 or (name != "sigma" and value > 1):
                raise ConfigError(f"mutation rates.{name}: {value!r} is outside [0, 1]")


@dataclass(frozen=True, slots=True)
class Template:
    """A template module: the shape and controller that nodes made from it copy."""

    module: Module
    controller: SineController

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {"module": self.module.to_dict(), "controller": self.controller.to_dict()}


def template_kind(index: int) -> type[Rectangle] | type[Disc]:
    """Template ``index`` is a rectangle for 0–3 and a disc for 4–7."""
    return Rectangle if index < N_TEMPLATES // 2 else Disc


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def max_offset(module: Module) -> float:
    """The largest controller offset a module allows: half its side-site angle."""
    return module.angle / 2.0


def random_module(kind: type[Rectangle] | type[Disc], rng: np.random.Generator) -> Module:
    """A module of ``kind`` with every parameter uniform in its range."""
    if kind is Rectangle:
        return Rectangle(
            _uniform(rng, RECT_SIZE_RANGE), _uniform(rng, RECT_SIZE_RANGE), _uniform(rng, RECT_ANGLE_RANGE)
        )
    return Disc(_uniform(rng, DISC_RADIUS_RANGE), _uniform(rng, DISC_ANGLE_RANGE))


def random_controller(rng: np.random.Generator, module: Module, *, feedback: bool = False) -> SineController:
    """A controller uniform in the ranges, its offset within ``+-angle/2`` of ``module``.

    Args:
        rng: the only source of randomness.
        module: the module the controller's joint moves.
        feedback: also draw the three closed-loop gains (after the sine genes); else they are 0.
    """
    bound = min(max_offset(module), math.pi)
    controller = SineController(
        amplitude=_uniform(rng, AMPLITUDE_RANGE),
        phase=_uniform(rng, PHASE_RANGE),
        frequency=_uniform(rng, FREQUENCY_RANGE),
        offset=float(rng.uniform(-bound, bound)),
    )
    if not feedback:
        return controller
    angle, contact, orientation = (_uniform(rng, GAIN_RANGE) for _ in range(3))
    return replace(controller, angle_gain=angle, contact_gain=contact, orientation_gain=orientation)


def _perturb(
    value: float, rate: float, scale: float, rng: np.random.Generator, doubling: bool = False
) -> float:
    # One draw decides the hit and, if hit, one more the Gaussian: the stream is the same whatever
    # the value, so a given rng state always mutates the same genes. ``doubling`` is the original's
    # x + N(x, scale) (compat switch ``doubling_mutation``): the same draws, centred on x.
    hit = rng.random() < rate
    noise = rng.normal(0.0, scale) if hit else 0.0
    if hit and doubling:
        noise += value
    return value + noise


def mutate_module(module: Module, rate: float, sigma: float, rng: np.random.Generator) -> Module:
    """Each shape gene with probability ``rate``: ``x + N(0, sigma * scale)``, then clipped."""
    if rate <= 0.0:
        return module
    if isinstance(module, Rectangle):
        width = _perturb(module.width, rate, sigma, rng)
        height = _perturb(module.height, rate, sigma, rng)
        angle = _perturb(module.angle, rate, sigma * math.pi, rng)
        return Rectangle(width, height, angle).clipped()
    radius = _perturb(module.radius, rate, sigma, rng)
    angle = _perturb(module.angle, rate, sigma * math.pi, rng)
    return Disc(radius, angle).clipped()


def mutate_controller(
    controller: SineController,
    rate: float,
    sigma: float,
    rng: np.random.Generator,
    module: Module,
    *,
    feedback: bool = False,
    doubling: bool = False,
) -> SineController:
    """Each controller gene with probability ``rate``: ``x + N(0, sigma * scale)``, then clipped.

    Args:
        controller: left untouched.
        rate: probability of each gene being perturbed.
        sigma: the perturbation's scale factor (see the module docstring).
        rng: the only source of randomness.
        module: the module the joint moves (bounds the offset).
        feedback: also perturb the three closed-loop gains (after the sine genes); else they are kept.
        doubling: the original's ``x + N(x, sigma * scale)`` for the sine genes (compat switch
            ``doubling_mutation``; the feedback gains, which the original lacks, keep ``N(0, .)``).
    """
    if rate <= 0.0:
        return controller.clipped(max_offset(module))
    mutated = replace(
        controller,
        amplitude=_perturb(controller.amplitude, rate, sigma, rng, doubling),
        phase=_perturb(controller.phase, rate, sigma, rng, doubling),
        frequency=_perturb(controller.frequency, rate, sigma * FREQUENCY_SCALE, rng, doubling),
        offset=_perturb(controller.offset, rate, sigma, rng, doubling),
    )
    if feedback:
        mutated = replace(
            mutated,
            angle_gain=_perturb(controller.angle_gain, rate, sigma * GAIN_SCALE, rng),
            contact_gain=_perturb(controller.contact_gain, rate, sigma * GAIN_SCALE, rng),
            orientation_gain=_perturb(controller.orientation_gain, rate, sigma * GAIN_SCALE, rng),
        )
    return mutated.clipped(max_offset(module))


def mutate_template(
    template: Template,
    rates: MutationRates,
    rng: np.random.Generator,
    *,
    feedback: bool = False,
    doubling: bool = False,
) -> Template:
    """Mutate a template's shape (morphological rate) and controller (controller rate)."""
    module = mutate_module(template.module, rates.morphology, rates.sigma, rng)
    controller = mutate_controller(
        template.controller, rates.controller, rates.sigma, rng, module, feedback=feedback, doubling=doubling
    )
    return Template(module, controller)


def random_templates(rng: np.random.Generator, *, feedback: bool = False) -> tuple[Template, ...]:
    """Eight random templates: 0–3 rectangles, 4–7 discs (with random feedback gains if ``feedback``)."""
    out = []
    for i in range(N_TEMPLATES):
        module = random_module(template_kind(i), rng)
        out.append(Template(module, random_controller(rng, module, feedback=feedback)))
    return tuple(out)


def original_templates(rng: np.random.Generator, *, feedback: bool = False) -> tuple[Template, ...]:
    """The original's 8 default templates (compat switch ``default_templates``), random controllers.

    Rectangles 0.5 x 0.8 (the original's 0.2 x 0.8 default clamped to the width range, as its
    first mutation clamps it), discs of radius 0.25, every side-site angle pi/2; each template's
    controller is drawn as :func:`random_controller` draws it.
    """
    out = []
    for i in range(N_TEMPLATES):
        if template_kind(i) is Rectangle:
            module: Module = Rectangle(RECT_SIZE_RANGE[0], 0.8, math.pi / 2)
        else:
            module = Disc(DISC_RADIUS_RANGE[0], math.pi / 2)
        out.append(Template(module, random_controller(rng, module, feedback=feedback)))
    return tuple(out)


def mutate_templates(
    templates: tuple[Template, ...],
    rates: MutationRates,
    rng: np.random.Generator,
    *,
    feedback: bool = False,
    doubling: bool = False,
) -> tuple[Template, ...]:
    """Mutate every template once (their feedback gains too if ``feedback``)."""
    return tuple(mutate_template(t, rates, rng, feedback=feedback, doubling=doubling) for t in templates)


def check_offset(where: str, module: Module, controller: SineController) -> None:
    """Raise :class:`GenomeError` unless ``|offset| <= angle / 2`` (what mutation keeps).

    A genome outside that bound would change under mutation rates of 0.
    """
    bound = min(max_offset(module), math.pi)
    if abs(controller.offset) > bound:
        raise GenomeError(
            f"{controller.offset!r} is outside +-{bound:.6g} (half the module's side-site angle)",
            at=(where, "controller", "offset"),
        )


# the original's CPPN/CE start
NETWORK_TEMPLATE_RATES = MutationRates(controller=0.5, morphology=0.5, sigma=0.5)


class TemplateSource:
    """Where a new genome's 8 templates come from.

    By default each genome draws its own :func:`random_templates`. With the compat switch
    ``default_templates`` the original's behaviour: one list of :func:`original_templates` per run,
    drawn from the first new genome's generator (so it is a function of the run's seed), handed to
    every genome, and mutated ``initial_mutations`` times at rates 0.5 on the way (the original
    mutates each CPPN and CE genome's copy once; direct and L-System genomes take it as it is).
    An encoding holds one source per instance.

    Args:
        shared_defaults: the compat switch ``default_templates``.
        feedback: closed-loop controllers (random feedback gains).
        doubling: the compat switch ``doubling_mutation`` for the initial mutations.
        initial_mutations: mutations of the shared list for each new genome.
    """

    def __init__(
        self, *, shared_defaults: bool, feedback: bool, doubling: bool = False, initial_mutations: int = 0
    ) -> None:
        self.shared_defaults = shared_defaults
        self.feedback = feedback
        self.doubling = doubling
        self.initial_mutations = initial_mutations
        self._shared: tuple[Template, ...] | None = None

    @classmethod
    def for_encoding(cls, compat: Compat, *, feedback: bool, network: bool) -> TemplateSource:
        """The source an encoding instance holds: its compat switches, and for the generator
        networks (CPPN, CE) one initial mutation of the shared list per genome, as the original."""
        return cls(
            shared_defaults=compat.default_templates,
            feedback=feedback,
            doubling=compat.doubling_mutation,
            initial_mutations=1 if network else 0,
        )

    def new(self, rng: np.random.Generator) -> tuple[Template, ...]:
        """The templates of a new genome."""
        if not self.shared_defaults:
            return random_templates(rng, feedback=self.feedback)
        if self._shared is None:
            self._shared = original_templates(rng, feedback=self.feedback)
        templates = self._shared
        for _ in range(self.initial_mutations):
            templates = mutate_templates(
                templates, NETWORK_TEMPLATE_RATES, rng, feedback=self.feedback, doubling=self.doubling
            )
        return templates
