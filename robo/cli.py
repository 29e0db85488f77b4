"""The ``robo`` command line. Its names and JSON are a contract that scripts rely on.

Bad input (:class:`robo.errors.InputError`, wherever it is detected) prints one line, ``robo: error: ...``, on
stderr and exits with status 2. A solver that did not converge (:class:`robo.errors.NotConverged`) prints one line
and exits with status 1. Anything else is a bug: its traceback is printed, then a line asking for a report, and the
exit status is 1.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import traceback
from typing import NoReturn

from robo import __version__
from robo.blockworld.families import FAMILY_HELP, parse_family
from robo.blockworld.readings import FIELDS, Readings, default
from robo.blockworld.simulator import SIZE, World, format_cells
from robo.errors import InputError, NotConverged, require
from robo.formalism.mdp import check_gamma


class UsageError(InputError):
    """Bad input to the command line itself (a flag or its value): reported in one line, exit status 2."""


# What the command prints after the traceback of a bug.
REPORT = ("robo: this is a bug in robo, not a problem with what you asked: please report it, with the command and "
          "the traceback above")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block
        raise UsageError(message)


def _gamma(text: str) -> float:
    try:
        return check_gamma(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _integer(text: str) -> int:
    """An integer written in ASCII digits, optionally negative; else ``ValueError``."""
    if not re.fullmatch(r"-?[0-9]+", text):
        raise ValueError(f"not an integer: {text!r}")
    return int(text)


def _bounded(name: str, lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            value = _integer(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be an integer from {lo} to {hi}, got {text!r}")
        return value
    return parse


# How the flag of each number-valued reading parses its text (the readings with choices take them as given).
_NUMBERS = {"gamma": _gamma, "sensor_range": _bounded("sensor range", 1, SIZE), "far": _bounded("far", 0, SIZE)}
# No number the CLI prints depends on the tie rule of a deterministic optimal policy, so it has no flag.
FLAGS = tuple(f for f in FIELDS if f.name != "tie_rule")


def _common(parser: argparse.ArgumentParser) -> None:
    """The flags of every reading (:mod:`robo.blockworld.readings`), with its default, and ``--json``."""
    parser.add_argument("--gamma", type=_gamma, default=default("gamma"),
                        help=f"discount rate in [0, 1) (default {default('gamma')})")
    parser.add_argument("--json", action="store_true", help="print JSON")
    sim = parser.add_argument_group("readings of the paper (defaults reproduce it)")
    for f in FLAGS:
        if f.name == "gamma":
            continue
        flag = "--" + f.name.replace("_", "-")
        if f.choices is not None:
            sim.add_argument(flag, choices=f.choices, default=default(f.name), help=f.help)
        else:
            sim.add_argument(flag, type=_NUMBERS[f.name], default=default(f.name), help=f"{f.help} (default "
                             f"{default(f.name)})")


def _family(text: str):
    try:
        return parse_family(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _positive(text: str) -> int:
    try:
        value = _integer(text)
        if value < 1:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    return value


def _scheduler(text: str) -> str:
    from robo.engine.distributed import check_scheduler
    try:
        return check_scheduler(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# Families larger than this run in resumable chunks on Dask by default.
DASK_WORLDS = 10_000
# Where a run in chunks is kept unless --run-dir says (robo.paths.runs).
RUN_DIR_DEFAULT = ("a directory named for its settings under <root>/.cache/robo/runs, where <root> is the checkout "
                   "(the nearest folder up that holds _toc.yml, else the working directory), or under "
                   "$ROBO_CACHE/runs when ROBO_CACHE is set")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="robo", description="Generalization over environments in the Robo blockworld.")
    parser.add_argument("--version", action="version", version=f"robo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("world", help="draw a world; its number of states and utilities")
    p.add_argument("cells", nargs="*", metavar="ROW,COL", help="blocked cells, 0..7 each; none: the empty world")
    _common(p)

    p = sub.add_parser("generalize", help="utility of a world's random optimal policy for a family")
    p.add_argument("cells", nargs="*", metavar="ROW,COL")
    p.add_argument("--family", type=_family, required=True, help=FAMILY_HELP)
    _common(p)

    p = sub.add_parser("rank", help="rank every world of a family by how well it generalizes over it")
    p.add_argument("--family", type=_family, required=True, help=FAMILY_HELP)
    p.add_argument("--no-symmetry", dest="use_symmetry", action="store_false",
                   help="share nothing between rotated or mirrored worlds: same numbers, far slower")
    _common(p)
    run = p.add_argument_group(
        "resumable chunks on Dask", f"Families of more than {DASK_WORLDS:,} worlds (three-block) run in chunks kept "
        "on disk, so that an interrupted run resumes; any option here does so for every family. The numbers are "
        "the same either way.")
    _cluster_arguments(run)
    run.add_argument("--chunk-worlds", type=_positive, metavar="N", help="evaluation worlds per chunk (default 32)")
    run.add_argument("--run-dir", metavar="PATH", help=f"where the run is kept (default: {RUN_DIR_DEFAULT})")
    run.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")

    p = sub.add_parser("train", help="train one policy on every world of a family; its utility there, over a test "
                       "family, and the ceiling")
    p.add_argument("--on", type=_family, required=True, metavar="FAMILY", help=f"the training worlds: {FAMILY_HELP}")
    p.add_argument("--method", default="several", metavar="METHOD",
                   help="several (policy improvement for several environments, the default), gradient (exact "
                        "gradient ascent) or best-single (the best training world's random optimal policy)")
    p.add_argument("--test", type=_family, metavar="FAMILY", help="the family to evaluate over (default: the "
                   "training family)")
    p.add_argument("--restarts", type=_natural("restarts", 0), default=2,
                   help="gradient: random starts besides the uniform policy (default 2)")
    p.add_argument("--seed", type=_natural("seed", 0), default=0, help="gradient: seed of the starts (default 0)")
    _common(p)

    p = sub.add_parser("reproduce", help="execute the chapters with papermill, then build the book")
    p.add_argument("--only", action="append", metavar="STEM", help="execute only this chapter (repeatable)")
    p.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                   help="override a parameter in every chapter that declares it (repeatable)")
    p.add_argument("--no-build", action="store_true", help="execute only; do not build the book")
    p.add_argument("--jobs", type=_positive, metavar="N", help="chapters executed at once (default: one per core)")
    p.add_argument("--fresh-kernels", action="store_true",
                   help="start each chapter's kernel anew, not forked from one that has imported the chapters' modules")

    p = sub.add_parser("pdf", help="print the executed book as one PDF, _build/pdf/robo.pdf (after robo reproduce)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("report", help="print the replication report, _build/pdf/report.pdf, from the executed "
                       "book's results (after robo reproduce)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("recover", help="search blockworlds consistent with the numbers printed for Figs. 2 and 3")
    p.add_argument("--figure", choices=("fig2", "fig3", "all"), default="all")
    p.add_argument("--seed", type=_natural("seed", 0), default=0, help="seed of the annealing (default 0)")
    p.add_argument("--max-blocks", type=_natural("max blocks", 0), default=4,
                   help="search every layout of up to this many blocks exhaustively (default 4)")
    p.add_argument("--anneal-blocks", type=_natural("anneal blocks", 1), default=10,
                   help="anneal over layouts of up to this many blocks (default 10)")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--budget-evaluations", type=_natural("evaluation budget", 1), default=None,
                        help="candidate layouts the annealing may evaluate (default 20000)")
    budget.add_argument("--budget-seconds", type=_seconds("time budget"), default=None,
                        help="seconds the annealing may run (not reproducible across machines)")
    p.add_argument("--output", metavar="PATH",
                   help="write the record there (robo/data/recovered.json is the stored one)")
    p.add_argument("--json", action="store_true", help="print the record as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    screen = p.add_argument_group(
        "screening every world of N blocks for B1", "With --figure fig3, --exhaustive-blocks N screens every "
        "symmetry class of N blocks on B1's own two numbers and scores the survivors on its cross numbers, in "
        "chunks kept on disk: the same command resumes a run that was stopped. With --output, the record there "
        "(the stored one if it does not exist yet) gets the screen's coverage.")
    screen.add_argument("--exhaustive-blocks", type=_bounded("exhaustive blocks", 0, 63), metavar="N",
                        help="the block count to screen, 0 to 63 (five blocks take minutes, six about 1.5 hours on "
                             "one core)")
    _cluster_arguments(screen)
    screen.add_argument("--run-dir", metavar="PATH", help=f"where the run is kept (default: {RUN_DIR_DEFAULT})")
    return parser


def _cluster_arguments(group) -> None:
    """``--scheduler`` and ``--workers``, for the commands that run in resumable chunks."""
    group.add_argument("--scheduler", type=_scheduler, metavar="ADDRESS",
                       help="local (default: a cluster of worker processes here), synchronous (this process) "
                            "or the address tcp://HOST:PORT of a running Dask scheduler")
    group.add_argument("--workers", type=_positive, metavar="N", help="worker processes of the local cluster "
                       "(default: one per core)")

def _natural(name: str, least: int):
    def parse(text: str) -> int:
        try:
            value = _integer(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {least}, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {least}, got {text!r}")
        return value
    return parse


def _seconds(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not value > 0 or value == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be a positive number of seconds, got {text!r}")
        return value
    return parse


def _readings(args) -> Readings:
    """The readings of the readings' flags (one conversion: :meth:`Readings.from_flat`), passed down as they are."""
    return Readings.from_flat(**{f.name: getattr(args, f.name) for f in FLAGS})


def _blocks(world: World) -> list[list[int]]:
    return [list(c) for c in world.blocks]


def cmd_world(args) -> tuple[dict, str]:
    from robo.paper.experiments import world_summary
    world = World.parse(args.cells)
    summary = world_summary(world, _readings(args))
    out = {"blocks": _blocks(world), "gamma": args.gamma, "n_states": summary["n_states"],
           "utility": {k: summary[k] for k in ("optimal", "random", "random_optimal")}}
    text = (f"{world}\n|S_E| = {out['n_states']}\n"
            + "\n".join(f"V(pi_{k}) = {v:.3f}" for k, v in out["utility"].items()))
    return out, text


def cmd_generalize(args) -> tuple[dict, str]:
    from robo.paper.experiments import generalize
    world = World.parse(args.cells)
    u = generalize(world, args.family, _readings(args))
    out = {"blocks": _blocks(world), "family": args.family.name, "n_worlds": len(args.family), "utility": u}
    return out, f"V_E(pi^rand*) over {args.family.name} ({len(args.family)} worlds) = {u:.3f}"


def _engine(args):
    """The Dask engine for ``rank``, or None to run in this process."""
    chosen = (args.scheduler, args.workers, args.chunk_worlds, args.run_dir)
    if len(args.family) <= DASK_WORLDS and all(x is None for x in chosen):
        return None
    from robo.engine.distributed import CHUNK_WORLDS, Engine
    return Engine(args.scheduler, args.workers, args.chunk_worlds or CHUNK_WORLDS, args.run_dir,
                  progress=not args.no_progress)


def cmd_rank(args) -> tuple[dict, str]:
    from robo.paper.experiments import rank
    engine = _engine(args)
    table = rank(args.family, _readings(args), engine=engine, use_symmetry=args.use_symmetry)
    if engine is not None and engine.progress:
        c = table.attrs["cost"]  # a run in chunks always reports its cost, with or without symmetry
        done = f"{c.computed} computed on {c.scheduler}" if c.computed else "nothing to compute"
        print(f"robo: a run of {c.chunks} chunks: {c.reused} found on disk, {done}, in {c.wall_seconds:.1f} s; "
              f"kept in {c.run_dir}", file=sys.stderr)
    worlds = [{"blocks": [list(c) for c in row.blocks], "n_states": int(row.n_states), "utility": float(row.utility)}
              for row in table.itertuples()]
    out = {"family": args.family.name, "n_worlds": len(worlds), "worlds": worlds}
    lines = [f"{'rank':>5} {'utility':>8} {'|S_E|':>5}  blocks"]
    lines += [f"{i + 1:>5} {w['utility']:8.3f} {w['n_states']:>5}  " + format_cells(w["blocks"])
              for i, w in enumerate(worlds)]
    return out, "\n".join(lines)


def cmd_train(args) -> tuple[dict, str]:
    from robo.beyond.several_experiments import METHODS, train_and_test
    from robo.formalism.mdp import check_choice
    check_choice("--method", args.method, METHODS)
    test = args.test or args.on
    u = train_and_test(args.on, args.method, test, _readings(args), restarts=args.restarts, seed=args.seed)
    out = {"on": args.on.name, "n_train": len(args.on), "method": args.method, "test": test.name,
           "n_test": len(test), "gamma": args.gamma, **u}
    if args.method == "gradient":
        out.update(restarts=args.restarts, seed=args.seed)
    text = (f"{args.method} policy trained on {args.on.name} ({len(args.on)} worlds)\n"
            f"train: V_E over {args.on.name} = {u['train_utility']:.3f}\n"
            f"test: V_E over {test.name} ({len(test)} worlds) = {u['test_utility']:.3f}\n"
            f"ceiling over {test.name} = {u['ceiling']:.3f}")
    return out, text


def cmd_reproduce(args) -> NoReturn:
    require("papermill", "robo reproduce")
    from robo.book.reproduce import ChapterFailed, plan, reproduce
    overrides = dict(args.parameter)
    if len(overrides) != len(args.parameter):
        raise UsageError("each parameter may be set once")
    plan(args.only, overrides)  # bad input fails here, before anything runs
    try:
        status = reproduce(args.only, overrides, build_book=not args.no_build, jobs=args.jobs,
                           fresh_kernels=args.fresh_kernels)
    except ChapterFailed as e:
        print(f"robo: {e}", file=sys.stderr)
        raise SystemExit(1) from None
    raise SystemExit(status)


def cmd_pdf(args) -> tuple[dict, str]:
    require("playwright", "robo pdf")
    from robo.book.pdf import build
    path = build()
    return {"pdf": str(path)}, f"wrote {path}"


def cmd_report(args) -> tuple[dict, str]:
    from robo.book.report import build
    path = build()
    return {"pdf": str(path)}, f"wrote {path}"


def cmd_recover(args) -> tuple[dict, str]:
    from robo.paper.recover import save, search
    if args.exhaustive_blocks is not None:
        return cmd_screen(args)
    for flag in ("scheduler", "workers", "run_dir"):
        if getattr(args, flag) is not None:
            raise UsageError(f"--{flag.replace('_', '-')} applies only to --exhaustive-blocks")
    if args.max_blocks > args.anneal_blocks:
        raise UsageError(f"--max-blocks ({args.max_blocks}) must not exceed --anneal-blocks ({args.anneal_blocks})")
    if args.anneal_blocks > 63:
        raise UsageError(f"--anneal-blocks must be at most 63, got {args.anneal_blocks}")
    if args.output is not None:
        _check_output(args.output)  # before the search, not after it
    evaluations = 20_000 if args.budget_evaluations is None and args.budget_seconds is None else args.budget_evaluations
    record = search(args.figure, seed=args.seed, max_blocks=args.max_blocks, anneal_blocks=args.anneal_blocks,
                    budget_evaluations=evaluations, budget_seconds=args.budget_seconds,
                    progress=not args.no_progress)
    if args.output is not None:
        save(record, args.output)
    lines = [f"tie rule: {record['tie_rule']}"]
    for name, w in record["worlds"].items():
        cells = format_cells(w["blocks"]) or "(empty)"
        res = ", ".join(f"{k} {v:+.2f}" for k, v in w["residuals"].items())
        verdict = (("exact" if w["matches"] else "reconstructed, within a printed unit") if w["reconstructed"]
                   else "differs")
        lines.append(f"{name}: {cells}  {verdict} ({res}); {w['matching_classes']} exactly matching classes found")
    for k, v in record.get("cross", {}).get("residuals", {}).items():
        lines.append(f"{k}: {record['cross']['values'][k]:.3f} ({v:+.2f})")
    if args.output is not None:
        lines.append(f"wrote {args.output}")
    return record, "\n".join(lines)


def cmd_screen(args) -> tuple[dict, str]:
    """``robo recover --figure fig3 --exhaustive-blocks N``: every class of N blocks screened for B1."""
    from robo.engine.distributed import Engine
    from robo.paper import coverage, screen
    from robo.paper.recover import own_targets, save
    from robo.paper.recovered import load
    if args.figure != "fig3":
        raise UsageError(f"--exhaustive-blocks screens B1 of Fig. 3: use it with --figure fig3, not {args.figure}")
    given = [f for f in ("max_blocks", "anneal_blocks", "budget_evaluations", "budget_seconds")
             if getattr(args, f) != build_parser().parse_args(["recover"]).__dict__[f]]
    if given:
        raise UsageError(f"--{given[0].replace('_', '-')} does not apply to --exhaustive-blocks")
    if args.output is not None:
        _check_output(args.output)  # before the scan, not after it
    engine = Engine(args.scheduler or "local", workers=args.workers, run_dir=args.run_dir,
                    progress=not args.no_progress)
    opt, rnd = own_targets("B1")
    result = screen.scan(args.exhaustive_blocks, opt.published, rnd.published, engine=engine)
    base = _load_record(args.output) if args.output is not None and os.path.exists(args.output) else load()
    partners = {"B2": base["B2"], "B3": base["B3"]}
    entry = coverage.from_scan(result, partners, screen.BAND,
                               how=f"robo recover --figure fig3 --exhaustive-blocks {args.exhaustive_blocks}")
    record = coverage.record_screens(base.record, [entry])
    if args.output is not None:
        save(record, args.output)
    lines = [f"{entry['blocks']} blocks: {entry['classes']:,} classes screened on B1's own numbers "
             f"({entry['wall_seconds']:,.0f} s in {len(result['sessions'])} session(s); run {result['cost'].run_dir})",
             f"{entry['within_band']} within {entry['band_units']:g} printed units of both, {entry['matching_own']} "
             f"matching them, {entry['matching_all']} matching all six numbers"]
    for c in entry["survivors"][:5]:
        lines.append(f"  {format_cells(c['blocks'])}: {c['n_match']} of 6 match, {c['distance']:.2f} printed units "
                     f"at worst (tie rule {c['tie_rule']})")
    lines.append(coverage.bound(record)["sentence"][0].upper() + coverage.bound(record)["sentence"][1:])
    if args.output is not None:
        lines.append(f"wrote {args.output}")
    return entry, "\n".join(lines)


def _check_output(path: str) -> None:
    """``--output``: a file that can be written (:func:`robo.paper.recover.check_output`, whose ``ValueError`` is
    about the path alone), else a :class:`UsageError`."""
    from robo.paper.recover import check_output
    try:
        check_output(path)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _load_record(path: str):
    """The record at ``--output``, read and parsed, else a :class:`UsageError` saying why not."""
    from robo.paper.recovered import load
    try:
        return load(path)
    except (OSError, ValueError, KeyError, TypeError) as e:  # unreadable, not JSON, or not a record
        raise UsageError(f"cannot read the record {path}: {type(e).__name__}: {e}") from None


COMMANDS = {"world": cmd_world, "generalize": cmd_generalize, "rank": cmd_rank, "train": cmd_train,
            "reproduce": cmd_reproduce, "pdf": cmd_pdf, "report": cmd_report, "recover": cmd_recover}


def main(argv=None) -> int:
    try:
        args, extra = build_parser().parse_known_args(argv)
        if extra:  # argparse takes "-1,0" for an option; say what is wrong with it
            if hasattr(args, "cells") and re.fullmatch(r"-[0-9]+,-?[0-9]+", extra[0]):
                World.parse(extra[:1])
            raise UsageError(f"unrecognized arguments: {' '.join(extra)}")
        out, text = COMMANDS[args.command](args)
    except InputError as e:
        print("robo: error: " + _one_line(e), file=sys.stderr)
        return 2
    except NotConverged as e:
        print("robo: did not converge: " + _one_line(e), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("robo: interrupted (a chunked run keeps its finished chunks: run the same command to resume)",
              file=sys.stderr)
        return 130
    except Exception:  # a bug: its traceback, then where to report it
        traceback.print_exc()
        print(REPORT, file=sys.stderr)
        return 1
    try:
        print(json.dumps(out) if args.json else text)
    except BrokenPipeError:  # e.g. `robo rank ... | head`: stop quietly, as the Python docs advise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split())


if __name__ == "__main__":
    sys.exit(main())
