"""The ``robo`` command line. Its names and JSON are a contract that scripts rely on.

Bad input prints one line, ``robo: error: ...``, on stderr and exits with status 2.
"""
from __future__ import annotations

import argparse
import json
import re
import sys

from . import __version__
from .blockworld import BUMP, ESTIMATE, LATERAL, STATES, SimulatorOptions, World
from .families import FAMILY_HELP, parse_family
from .mdp import GAMMA, check_gamma
from .policies import TIES
from .rewards import INEQUALITIES, PRECEDENCE, RewardFunction


class UsageError(Exception):
    """Bad input: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block
        raise UsageError(message)


def _gamma(text: str) -> float:
    try:
        return check_gamma(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _sensor_range(text: str) -> int:
    try:
        return SimulatorOptions(sensor_range=int(text)).sensor_range
    except ValueError:
        raise argparse.ArgumentTypeError(f"sensor range must be an integer from 1 to 8, got {text!r}") from None


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gamma", type=_gamma, default=GAMMA, help="discount rate in [0, 1) (default 0.95)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    sim = parser.add_argument_group("readings of the paper (defaults reproduce it)")
    sim.add_argument("--lateral", choices=LATERAL, default="turn")
    sim.add_argument("--bump", choices=BUMP, default="turn")
    sim.add_argument("--states", choices=STATES, default="reachable")
    sim.add_argument("--estimate", choices=ESTIMATE, default="reachable")
    sim.add_argument("--sensor-range", type=_sensor_range, default=5)
    sim.add_argument("--inequalities", choices=INEQUALITIES, default="strict")
    sim.add_argument("--precedence", choices=PRECEDENCE, default="reward")
    sim.add_argument("--ties", choices=TIES, default="exact")


def _family(text: str):
    try:
        return parse_family(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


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
    return parser


def _settings(args) -> dict:
    return dict(options=SimulatorOptions(args.lateral, args.bump, args.states, args.estimate, args.sensor_range),
                reward=RewardFunction(inequalities=args.inequalities, precedence=args.precedence),
                ties=args.ties, gamma=args.gamma)


def _blocks(world: World) -> list[list[int]]:
    return [list(c) for c in world.blocks]


def cmd_world(args) -> dict:
    from .experiments import world_summary
    world = World.parse(args.cells)
    summary = world_summary(world, **_settings(args))
    out = {"blocks": _blocks(world), "gamma": args.gamma, "n_states": summary["n_states"],
           "utility": {k: summary[k] for k in ("optimal", "random", "random_optimal")}}
    text = (f"{world}\n|S_E| = {out['n_states']}\n"
            + "\n".join(f"V(pi_{k}) = {v:.3f}" for k, v in out["utility"].items()))
    return out, text


def cmd_generalize(args) -> dict:
    from .experiments import generalize
    world = World.parse(args.cells)
    u = generalize(world, args.family, **_settings(args))
    out = {"blocks": _blocks(world), "family": args.family.name, "n_worlds": len(args.family), "utility": u}
    return out, f"V_E(pi^rand*) over {args.family.name} ({len(args.family)} worlds) = {u:.3f}"


def cmd_rank(args) -> dict:
    from .experiments import rank
    table = rank(args.family, **_settings(args), use_symmetry=args.use_symmetry)
    worlds = [{"blocks": [list(c) for c in row.blocks], "n_states": int(row.n_states), "utility": float(row.utility)}
              for row in table.itertuples()]
    out = {"family": args.family.name, "n_worlds": len(worlds), "worlds": worlds}
    lines = [f"{'rank':>5} {'utility':>8} {'|S_E|':>5}  blocks"]
    lines += [f"{i + 1:>5} {w['utility']:8.3f} {w['n_states']:>5}  " + " ".join(f"{r},{c}" for r, c in w["blocks"])
              for i, w in enumerate(worlds)]
    return out, "\n".join(lines)


COMMANDS = {"world": cmd_world, "generalize": cmd_generalize, "rank": cmd_rank}


def main(argv=None) -> int:
    try:
        args, extra = build_parser().parse_known_args(argv)
        if extra:  # argparse takes "-1,0" for an option; say what is wrong with it
            if hasattr(args, "cells") and re.fullmatch(r"-\d+,-?\d+", extra[0]):
                World.parse(extra[:1])
            raise UsageError(f"unrecognized arguments: {' '.join(extra)}")
        out, text = COMMANDS[args.command](args)
    except (UsageError, ValueError) as e:
        print(f"robo: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(out) if args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
