"""robotd-bench optimizer: the MPA on standard functions, several seeds, a table and JSON."""

from __future__ import annotations

import argparse
import time

import numpy as np

from robotd.planning.mpa import Variant, minimize

from .functions import FUNCTIONS
from .report import table, write_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("optimizer", help="MPA (original or improved) on standard test functions")
    p.add_argument("--function", choices=sorted(FUNCTIONS), default="sphere")
    p.add_argument("--dim", type=int, default=30)
    p.add_argument("--population", type=int, default=25)
    p.add_argument("--iterations", type=int, default=500)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--variant", choices=["original", "improved"], default="original")
    p.add_argument("--fads", type=float, default=0.2, help="FADs probability (0.2 in MPA.m, 0.1 in the paper)")
    p.add_argument("--json", metavar="FILE", help="also write the result as JSON")
    p.set_defaults(func=run)


def benchmark(function: str, dim: int, population: int, iterations: int, seeds: int, variant: Variant, fads: float) -> dict:
    f, bound = FUNCTIONS[function]
    lo, hi = -bound * np.ones(dim), bound * np.ones(dim)
    best, evaluations = [], 0
    t0 = time.perf_counter()
    for seed in range(seeds):
        res = minimize(f, lo, hi, population=population, iterations=iterations, variant=variant, fads=fads, rng=np.random.default_rng(seed))
        best.append(float(res.best_f))
        evaluations = res.evaluations
    wall = time.perf_counter() - t0
    return {
        "function": function,
        "variant": variant,
        "dim": dim,
        "population": population,
        "iterations": iterations,
        "fads": fads,
        "evaluations": evaluations,
        "best": best,
        "mean": float(np.mean(best)),
        "std": float(np.std(best)),
        "wall_s": wall,
    }


def run(args: argparse.Namespace) -> int:
    r = benchmark(args.function, args.dim, args.population, args.iterations, args.seeds, args.variant, args.fads)
    print(
        table(
            ["function", "variant", "dim", "pop", "iter", "evals/seed", "mean", "std", "min", "max", "wall s"],
            [[r["function"], r["variant"], r["dim"], r["population"], r["iterations"], r["evaluations"], r["mean"], r["std"], min(r["best"]), max(r["best"]), r["wall_s"]]],
        )
    )
    if args.json:
        write_json(args.json, r)
    return 0
