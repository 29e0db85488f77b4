"""The book's chapters and their parameters, declared as data.

Each chapter is a notebook ``notebooks/<stem>.ipynb`` whose one cell tagged
``parameters`` is written from the defaults declared here (:mod:`robo.book.parameters_cell`).
``robo reproduce -p NAME VALUE`` and :func:`robo.book.chapter.open` validate
values against these declarations, so a bad value fails at once with one line.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from robo.blockworld.families import FAMILY_HELP, parse_family
from robo.blockworld.readings import BY_NAME, FIELDS, default
from robo.blockworld.simulator import HEADINGS, N_HEADINGS, SIZE, World, format_cells
from robo.errors import InputError
from robo.formalism.mdp import check_gamma
from robo.paper.published import SECT_9_1


@dataclass(frozen=True)
class Parameter:
    """A notebook parameter: its default, how text converts to it, and what is allowed.

    ``value`` is the default, or a function of no arguments that computes it when it is first asked for
    (so that declaring the chapters reads no data file).
    """

    name: str
    value: Any
    convert: Callable[[Any], Any]  # raises ValueError with a one-line message
    help: str

    @property
    def default(self):
        return self.value() if callable(self.value) else self.value

    def check(self, value):
        try:
            return self.convert(value)
        except (TypeError, ValueError) as e:
            raise InputError(f"parameter {self.name}: {e}") from None


def _integer(lo: int, hi: int | None = None):
    def convert(value):
        allowed = f"an integer from {lo} to {hi}" if hi is not None else f"an integer >= {lo}"
        if isinstance(value, bool):
            raise InputError(f"must be {allowed}, got {value!r}")
        try:
            number = int(value)
            if number != float(value):
                raise ValueError
        except (TypeError, ValueError):
            raise InputError(f"must be {allowed}, got {value!r}") from None
        if number < lo or (hi is not None and number > hi):
            raise InputError(f"must be {allowed}, got {value!r}")
        return number
    return convert


# Names allowed that live in modules costly to import (the kernels, pandas): looked up at the first check, so that
# declaring the chapters, and a page that only reads results, imports none of them.
def _steps():
    from robo.beyond.several import STEPS
    return STEPS


def _curve_methods():
    from robo.beyond.several_experiments import CURVE_METHODS
    return CURVE_METHODS


def _scopes():
    from robo.paper.interpretations import SCOPES
    return SCOPES


def _choice(allowed):
    """Values among ``allowed``: a sequence, or a function of no arguments that returns one."""
    def convert(value):
        if callable(allowed):
            return _choice(allowed())(value)
        if value not in allowed:
            raise InputError(f"must be one of {', '.join(allowed)}, got {value!r}")
        return value
    return convert


def _boolean(value):
    if isinstance(value, str) and value in ("True", "False"):
        return value == "True"
    if not isinstance(value, bool):
        raise InputError(f"must be True or False, got {value!r}")
    return value


def _cells(value):
    if not isinstance(value, str):
        raise InputError(f"must be cells written 'ROW,COL ROW,COL ...' (0..{SIZE - 1}), got {value!r}")
    World.parse(value.split())
    return value


def _names(allowed):
    """Distinct names among ``allowed`` (as :func:`_choice` takes it), separated by commas."""
    def convert(value):
        if callable(allowed):
            return _names(allowed())(value)
        names = value.split(",") if isinstance(value, str) else []
        if not names or any(n not in allowed for n in names) or len(set(names)) != len(names):
            raise InputError(f"must be distinct names of {', '.join(allowed)}, separated by commas, got {value!r}")
        return value
    return convert


def _scheduler(value):
    from robo.engine.distributed import SCHEDULER_HELP, check_scheduler
    if not isinstance(value, str):
        raise InputError(f"must be {SCHEDULER_HELP}, got {value!r}")
    return check_scheduler(value)


def _pose(value):
    parts = str(value).split(",")
    try:
        row, col, heading = int(parts[0]), int(parts[1]), parts[2]
        if len(parts) != 3 or heading not in HEADINGS or not (0 <= row < SIZE and 0 <= col < SIZE):
            raise ValueError
    except (ValueError, IndexError):
        raise InputError(f"must be a pose 'ROW,COL,H' with ROW, COL in 0..{SIZE - 1} and H one of "
                         f"{', '.join(HEADINGS)}, got {value!r}") from None
    return value


def pose_number(value: str) -> int:
    """``"ROW,COL,H"`` -> the pose number ``(row * 8 + col) * 4 + heading``."""
    row, col, heading = _pose(value).split(",")
    return (int(row) * SIZE + int(col)) * N_HEADINGS + HEADINGS.index(heading)


def _family(value):
    if not isinstance(value, str):
        raise InputError(f"must be a family ({FAMILY_HELP}), got {value!r}")
    parse_family(value)
    return value


def _positive_fraction(value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"must be a number in (0, 1), got {value!r}") from None
    if not 0 < x < 1:
        raise InputError(f"must be a number in (0, 1), got {value!r}")
    return x


def _number(lo, hi, lo_open, what):
    def convert(value):
        try:
            x = float(value)
            if isinstance(value, bool):
                raise ValueError
        except (TypeError, ValueError):
            raise InputError(f"must be {what}, got {value!r}") from None
        if (x <= lo if lo_open else x < lo) or (hi is not None and x > hi):
            raise InputError(f"must be {what}, got {value!r}")
        return x
    return convert


_unit = _number(0.0, 1.0, False, "a number in [0, 1]")
_fraction_closed = _number(0.0, 1.0, True, "a number in (0, 1]")
_nonnegative = _number(0.0, None, False, "a number >= 0")

def _reading(name: str) -> Parameter:
    """The chapter parameter of one reading of :mod:`robo.blockworld.readings`: its default, values and help."""
    f = BY_NAME[name]
    if f.choices is not None:
        convert = _choice(f.choices)
    else:
        convert = {"gamma": check_gamma, "sensor_range": _integer(1, SIZE), "far": _integer(0, SIZE)}[name]
    return Parameter(name, default(name), convert, f.help)


GAMMA = _reading("gamma")
SETTINGS = tuple(_reading(f.name) for f in FIELDS if f.name != "tie_rule")  # every chapter run under the readings
TIE_RULE = _reading("tie_rule")  # for the chapters with a deterministic optimal policy


def _example(name: str):
    def default():
        from robo.paper.recovered import example_worlds
        return format_cells(example_worlds()[name])
    return default


# The worlds of the lost figures: by default the reconstructions stored in robo/data/recovered.json
# (see robo.paper.recovered), B1 and B3 in the orientation the cross numbers need.
EXAMPLE_WORLDS = (
    Parameter("fig2", _example("fig2"), _cells, "the sample world of Fig. 2 (reconstructed)"),
    Parameter("b1", _example("B1"), _cells, "world B1 of Fig. 3 (reconstructed)"),
    Parameter("b2", _example("B2"), _cells, "world B2 of Fig. 3 (reconstructed)"),
    Parameter("b3", _example("B3"), _cells, "world B3 of Fig. 3 (reconstructed)"),
)


@dataclass(frozen=True)
class ChapterSpec:
    """A chapter: its notebook's stem, its title and its parameters.

    ``after`` names the chapters whose cached results it reads, so that ``robo reproduce`` runs it once they
    have finished (not beside them, computing the same results twice); ``alone`` says that it times
    itself, so nothing runs beside it: always (True), or when the boolean parameter it names is on.
    """

    stem: str
    title: str
    parameters: tuple[Parameter, ...] = field(default=())
    after: tuple[str, ...] = ()
    alone: bool | str = False

    def parameter(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def runs_alone(self, params: dict) -> bool:
        """Whether the chapter runs with no other beside it, when run with ``params`` (the rest at their defaults)."""
        if isinstance(self.alone, str):
            switch = self.parameter(self.alone)
            return bool(switch.check(params.get(switch.name, switch.default)))
        return self.alone

    @property
    def defaults(self) -> dict:
        return {p.name: p.default for p in self.parameters}

    def changed(self, recorded: dict) -> dict:
        """The parameters among ``recorded`` (a results file's) whose values are not their defaults, by name."""
        return {p.name: recorded[p.name] for p in self.parameters
                if p.name in recorded and recorded[p.name] != p.check(p.default)}


# Sect. 9.1's experiment (how-many-blocks; interpretations scores its peak), by default the paper's setup
BLOCKS_RUNS = (
    Parameter("max_blocks", SECT_9_1["max_blocks"], _integer(1, SIZE * SIZE - 1), "worlds have 1..max_blocks blocks"),
    Parameter("worlds_per_count", SECT_9_1["worlds_per_count"], _integer(1), "random worlds per number of blocks"),
    Parameter("runs", 30, _integer(2), "independent runs (seeds)"),
    Parameter("seed", 0, _integer(0), "seed of the first run"),
)
SCOPE = Parameter("scope", "all", _choice(_scopes), "the combinations of the readings scored: all, the defaults with "
                  "each one change from them and the literal reading (neighbours), or the defaults and the literal")


def _pick(*names):
    return tuple(p for p in EXAMPLE_WORLDS if p.name in names)


CHAPTERS = (
    ChapterSpec("formalism", "The formalism and the simulator (Sects. 2-3)", SETTINGS + (
        Parameter("example", "0,4 2,0 2,5", _cells, "world of the Fig. 1 drawing"),
        Parameter("pose", "2,4,N", _pose, "the robot's pose in the Fig. 1 drawing"),
        Parameter("world", "2,5 5,2", _cells, "world whose states and transitions are listed"),
    )),
    ChapterSpec("utility", "Utility of a policy (Sect. 4, Example 1)", SETTINGS + _pick("fig2") + (
        Parameter("n_policies", 300, _integer(1), "random stochastic policies drawn to compare with the optimal one"),
        Parameter("seed", 0, _integer(0), "seed of the random stochastic policies"),
    )),
    ChapterSpec("extension", "The state action space and extension (Sect. 5, Examples 2-3)",
                SETTINGS + _pick("b1", "b2", "b3") + (TIE_RULE,)),
    ChapterSpec("optimal-actions", "Random optimal policies (Sect. 6, Example 4)",
                SETTINGS + _pick("b1", "b2", "b3") + (
        Parameter("comparison_family", "one-block", _family, f"family to compare the policies over ({FAMILY_HELP})"),
        TIE_RULE,
    )),
    ChapterSpec("how-many-blocks", "How many blocks? (Sect. 9.1)", SETTINGS + BLOCKS_RUNS + (
        Parameter("peak_window", 1, _integer(0),
                  "a run peaking this many blocks from the paper's peak counts as near it"),
    )),
    ChapterSpec("one-block", "One-block environments (Sect. 9.2)", SETTINGS),
    ChapterSpec("two-block", "Two-block environments (Sect. 9.3)", SETTINGS + (SCOPE,)),
    ChapterSpec("explore", "Explore the worlds of one and two blocks", SETTINGS, after=("one-block", "two-block")),
    ChapterSpec("three-block", "Three-block environments (beyond the paper)", SETTINGS + (
        Parameter("family", "random:3:500:0", _family,
                  "the family: a sample of three-block worlds by default, three-block for all "
                  f"{math.comb(SIZE * SIZE, 3):,}"),
        Parameter("scheduler", "local", _scheduler, "where the chunks run: local, synchronous or tcp://HOST:PORT"),
        Parameter("chunk_worlds", 32, _integer(1), "evaluation worlds per chunk"),
    )),
    ChapterSpec("recovered-figures", "Recovering the lost figures", (
        Parameter("tie_samples", 2000, _integer(1), "random tie-breakings of the empty world's optimal policy"),
        Parameter("seed", 0, _integer(0), "seed of the tie-breakings"),
    )),
    ChapterSpec("learning", "Learning from experience (beyond the paper)", SETTINGS + _pick("b1", "b2", "b3") + (
        Parameter("steps", 200_000, _integer(1), "environment steps per learner"),
        Parameter("seeds", 5, _integer(2), "learners (seeds) per world for the curves and Example 2"),
        Parameter("rank_seeds", 5, _integer(2), "learners (seeds) per training world for Sect. 9.2"),
        Parameter("alpha", 1.0, _fraction_closed, "learning rate alpha / (1 + n)**omega: alpha"),
        Parameter("omega", 0.7, _unit, "learning rate alpha / (1 + n)**omega: omega"),
        Parameter("epsilon_start", 1.0, _unit, "exploration rate at the start"),
        Parameter("epsilon_end", 1.0, _unit, "exploration rate at the end of its decay"),
        Parameter("epsilon_fraction", 0.5, _fraction_closed, "share of the steps over which exploration decays"),
        Parameter("tolerance", 0.0, _nonnegative, "learned actions within this of the best count as tied"),
        Parameter("dynamics", "realization", _choice(("realization", "pose")), "how the simulator is sampled"),
        Parameter("checkpoints", 20, _integer(1), "exact evaluations along each learning curve"),
        Parameter("fraction", 0.95, _positive_fraction, "share of V(pi*) a learner must reach (steps to reach)"),
        Parameter("band", 0.95, _positive_fraction, "confidence level of the learning curves' band"),
    )),
    ChapterSpec("several-environments", "Learning in several environments at once (beyond the paper)", SETTINGS + (
        Parameter("three_block_sample", 200, _integer(1), "random three-block worlds in the sample family"),
        Parameter("seed", 0, _integer(0), "seed of the sample, the gradient's restarts, the draws and the bootstrap"),
        Parameter("restarts", 2, _integer(0), "random starts of gradient ascent besides the uniform policy"),
        Parameter("step", "natural", _choice(_steps), "how gradient ascent steps: natural gradient or plain"),
        Parameter("curve_family", "two-block", _family, f"the family of the train-test curve ({FAMILY_HELP})"),
        Parameter("max_train_worlds", 64, _integer(1), "the largest training set of the curve (m = 1, 2, 4, ...)"),
        Parameter("draws", 5, _integer(2), "independent draws of the training sets per m"),
        Parameter("curve_methods", "several,best-single,q-learning", _names(_curve_methods),
                  "the methods on the curve, separated by commas"),
        Parameter("steps", 20_000, _integer(1), "environment steps per Q-learner, whatever m"),
        Parameter("resamples", 2000, _integer(1), "bootstrap resamples of each interval"),
        Parameter("band", 0.95, _positive_fraction, "confidence level of the intervals"),
        Parameter("selection_family", "one-block", _family,
                  f"the family training sets are chosen from ({FAMILY_HELP})"),
        Parameter("selection_size", 8, _integer(1), "the largest training set chosen"),
    )),
    ChapterSpec("predictors", "Predicting a good training world (beyond the paper)", SETTINGS + (
        Parameter("three_block_sample", 200, _integer(10), "random three-block worlds in the sample family"),
        Parameter("seed", 0, _integer(0), "seed of the sample and of the held-out folds"),
        Parameter("folds", 5, _integer(2), "held-out folds for the ridge combination"),
        Parameter("top", 0.1, _positive_fraction, "share of the best worlds the top-k hit rate looks for"),
    )),
    ChapterSpec("extension-by-similarity", "Similar actions for similar unknown states (beyond the paper)",
                SETTINGS + _pick("b1", "b2", "b3") + (
        Parameter("distance", "l1", _choice(("l1", "linf", "l2")), "distance between readings"),
        Parameter("k", 1, _integer(1), "nearest known states whose rows are averaged"),
    )),
    ChapterSpec("performance", "Performance", (
        Parameter("live", True, _boolean, "time the two-block experiment while the page is built"),
    ), alone="live"),
    ChapterSpec("interpretations", "Reading the paper: every interpretation scored", (GAMMA, SCOPE) + BLOCKS_RUNS,
                after=("how-many-blocks", "two-block")),
    ChapterSpec("scorecard", "Scorecard: every published number beside ours", (
        Parameter("close", 0.01, _positive_fraction, "relative difference still called close"),
    )),
    ChapterSpec("rerun", "Re-running with new parameters"),
    ChapterSpec("intro", "robo: the paper, reproduced"),  # the landing page reads the scorecard, so it runs after it
    ChapterSpec("build", "Building the book"),  # it reads how every other page was made, so it runs last
)

_BY_STEM = {c.stem: c for c in CHAPTERS}


def chapter(stem: str) -> ChapterSpec:
    try:
        return _BY_STEM[stem]
    except KeyError:
        raise InputError(f"unknown chapter {stem!r}: chapters are {', '.join(_BY_STEM)}") from None


def stems() -> tuple[str, ...]:
    return tuple(_BY_STEM)
