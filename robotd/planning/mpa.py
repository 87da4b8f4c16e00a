"""The marine predators algorithm (paper eqs 16-21) and its information-sharing variant (eq 22).

`original` follows the authors' reference code (Faramarzi et al. 2020, MPA.m), which differs from
several write-ups:

- per iteration: clamp + evaluate + marine memory, the phase update, clamp + evaluate + marine
  memory, then the FADs step once for the whole population: two population evaluations;
- marine memory: an individual keeps its previous position only where the previous fitness is
  strictly better;
- phases by strict inequalities: t < T/3 (Brownian around self, eq 17); T/3 < t < 2T/3 with the
  first half Lévy around itself and the second half Brownian around the elite (eq 18); otherwise
  Lévy around the elite (eq 19);
- RL = 0.05 Lévy(β = 1.5) by Mantegna's method, RB standard normal, R uniform per element,
  CF = (1 - t/T)^(2t/T);
- FADs (eq 20): with probability FADs, X += CF (LB + R (UB - LB)) ⊙ U with U = rand < FADs; else
  X += (FADs (1 - r) + r) (X[perm1] - X[perm2]).

`improved` adds the information-sharing update of eq 22 in the first third of the iterations: after
the eq 17 update has been evaluated and remembered, every individual except one chosen at random and
the worst one moves by

    X_i = P_i + f_r R ⊙ (P_m - P_n)              for the first half,
    X_i = P_i + f_r R ⊙ (E - P_i + P_m - P_n)    for the second half,  m ≠ n ≠ i,
    f_r = 0.5 (sin(2π 0.25 t) t/T + 1),

and the result is evaluated and remembered in turn (so the first third costs three population
evaluations per iteration instead of two; `MPAResult.evaluations` counts them). Read as a
replacement of eq 17 instead, the variant converges far worse on the standard test functions
(30-D sphere ~2e-4 instead of ~1e-22), contrary to what the paper reports; as an added step it
converges faster than the original (sphere ~1e-26, Rastrigin 0, Ackley ~4e-14).

f_r is implemented as printed. With integer t, sin(2π 0.25 t) = sin(π t / 2) only takes 0, 1, 0, -1,
so f_r cycles through 0.5, 0.5 (1 + t/T), 0.5, 0.5 (1 - t/T).

The optimiser minimises (eq 21 is written for maximisation; we minimise consistently).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Fitness = Callable[[NDArray[np.float64]], NDArray[np.float64]]
Variant = Literal["original", "improved"]


@dataclass
class MPAResult:
    """best_x (D,), best_f, history: best fitness after each iteration, evaluations: fitness rows."""

    best_x: NDArray[np.float64]
    best_f: float
    history: list[float] = field(default_factory=list)
    evaluations: int = 0
    iterations: int = 0
    wall_s: float = 0.0
    stopped_early: bool = False


def levy(rng: np.random.Generator, shape: tuple[int, ...], beta: float = 1.5) -> NDArray[np.float64]:
    """Lévy-stable steps by Mantegna's algorithm: u / |v|^(1/β), u ~ N(0, σ_u²), v ~ N(0, 1)."""
    sigma_u = _mantegna_sigma(beta)
    u = rng.normal(0.0, sigma_u, shape)
    v = rng.normal(0.0, 1.0, shape)
    return u / np.abs(v) ** (1 / beta)


@lru_cache(maxsize=8)
def _mantegna_sigma(beta: float) -> float:
    """σ_u of Mantegna's method for index β."""
    num = math.gamma(1 + beta) * math.sin(math.pi * beta / 2)
    den = math.gamma((1 + beta) / 2) * beta * 2 ** ((beta - 1) / 2)
    return float((num / den) ** (1 / beta))


def sharing_factor(t: int, iterations: int) -> float:
    """f_r of eq 22, as printed."""
    return 0.5 * (math.sin(2 * math.pi * 0.25 * t) * t / iterations + 1.0)


def minimize(
    fitness: Fitness,
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    population: int = 50,
    iterations: int = 100,
    variant: Variant = "improved",
    fads: float = 0.1,
    p: float = 0.5,
    rng: np.random.Generator | None = None,
    initial: ArrayLike | None = None,
    time_budget: float | None = None,
    target: float | None = None,
    initial_fitness: ArrayLike | None = None,
    lean: bool = False,
) -> MPAResult:
    """Minimise `fitness` over the box [lower, upper].

    fitness: maps an (N, D) array of candidates to N values (lower is better; non-finite values are
    treated as +inf). initial: optional (M, D) rows placed first in the initial population (warm
    start); the rest is uniform in the box (eq 16). time_budget [s]: stop after the iteration in which
    it is exceeded (anytime use). target: stop as soon as the best fitness is <= target.

    initial_fitness: the fitness of a complete initial population (N rows given in `initial`),
    already known to the caller: the first evaluation is skipped. lean: one population evaluation
    per iteration instead of two (the FADs step of eq 20 is applied to the phase update before the
    single evaluation; with the improved variant, eq 22 takes the place of eq 17 every other
    iteration of the first third), for callers that pay a fixed cost per evaluation call (the local
    refinement inside a control step).
    """
    if variant not in ("original", "improved"):
        raise ValueError(f"variant must be 'original' or 'improved', got {variant!r}")
    rng = np.random.default_rng() if rng is None else rng
    lb = np.asarray(lower, dtype=float).ravel()
    ub = np.asarray(upper, dtype=float).ravel()
    if lb.shape != ub.shape or np.any(ub < lb):
        raise ValueError("lower and upper must have the same shape and lower <= upper")
    n, dim = int(population), lb.size
    if n < 4:
        raise ValueError("population must be at least 4")
    t_start = time.perf_counter()

    prey = lb + rng.random((n, dim)) * (ub - lb)
    if initial is not None:
        init = np.atleast_2d(np.asarray(initial, dtype=float))[:n]
        prey[: init.shape[0]] = init

    evaluations = 0

    def evaluate(x: NDArray[np.float64]) -> NDArray[np.float64]:
        nonlocal evaluations
        f = np.asarray(fitness(x), dtype=float).reshape(n)
        evaluations += n
        return np.where(np.isfinite(f), f, np.inf)

    best_x = prey[0].copy()
    best_f = math.inf
    prey_old = fit_old = None
    history: list[float] = []
    half = n // 2
    first_half = np.arange(n) < half
    stopped = False
    t = 0

    def detect_and_remember(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Clamp, evaluate, update the top predator, then marine memory."""
        nonlocal best_x, best_f, prey_old, fit_old
        x = np.minimum(np.maximum(x, lb), ub)  # np.clip's values (lb <= ub), less dispatch
        f = evaluate(x)
        i = int(np.argmin(f))
        if f[i] < best_f:
            best_f, best_x = float(f[i]), x[i].copy()
        if prey_old is None:
            prey_old, fit_old = x, f
        keep_old = fit_old < f
        x = np.where(keep_old[:, None], prey_old, x)
        f = np.where(keep_old, fit_old, f)
        prey_old, fit_old = x, f
        return x, f

    if initial_fitness is not None:
        f0 = np.asarray(initial_fitness, dtype=float).reshape(-1)
        if f0.shape != (n,) or prey.shape[0] != n or initial is None or np.atleast_2d(initial).shape[0] < n:
            raise ValueError("initial_fitness needs a complete initial population of `population` rows")
        f0 = np.where(np.isfinite(f0), f0, np.inf)
        i0 = int(np.argmin(f0))
        best_f, best_x = float(f0[i0]), prey[i0].copy()
        prey_old, fit_old = prey, f0
    if lean:
        return _minimize_lean(
            detect_and_remember, lambda: (best_x, best_f), prey, fit_old, lb, ub, n, dim, iterations, variant, fads, p,
            rng, first_half, history, t_start, time_budget, target, lambda: evaluations,
        )

    known = initial_fitness is not None
    while t < iterations:
        if known:  # the caller's fitness of the initial population stands for the first evaluation
            fit, known = fit_old, False
        else:
            prey, fit = detect_and_remember(prey)

        elite = np.broadcast_to(best_x, (n, dim))
        cf = (1 - t / iterations) ** (2 * t / iterations)
        rl = 0.05 * levy(rng, (n, dim))
        rb = rng.normal(size=(n, dim))
        r = rng.random((n, dim))

        if t < iterations / 3:
            new = prey + p * r * (rb * (elite - rb * prey))  # eq 17
            if variant == "improved":  # eq 22 as an added step, on what the marine memory kept
                prey, fit = detect_and_remember(new)
                elite = np.broadcast_to(best_x, (n, dim))
                new = _share_information(prey, fit, elite, t, iterations, rng, first_half)
        elif iterations / 3 < t < 2 * iterations / 3:  # eq 18
            levy_self = prey + p * r * (rl * (elite - rl * prey))
            brown_elite = elite + p * cf * (rb * (rb * elite - prey))
            new = np.where(first_half[:, None], levy_self, brown_elite)
        else:  # eq 19
            new = elite + p * cf * (rl * (rl * elite - prey))

        prey, fit = detect_and_remember(new)

        # eddy formation and FADs (eq 20), once per iteration for the whole population
        if rng.random() < fads:
            u = rng.random((n, dim)) < fads
            prey = prey + cf * ((lb + rng.random((n, dim)) * (ub - lb)) * u)
        else:
            rr = rng.random()
            prey = prey + (fads * (1 - rr) + rr) * (prey[rng.permutation(n)] - prey[rng.permutation(n)])

        t += 1
        history.append(best_f)
        if target is not None and best_f <= target:
            stopped = t < iterations
            break
        if time_budget is not None and time.perf_counter() - t_start > time_budget:
            stopped = t < iterations
            break

    return MPAResult(
        best_x=best_x,
        best_f=best_f,
        history=history,
        evaluations=evaluations,
        iterations=t,
        wall_s=time.perf_counter() - t_start,
        stopped_early=stopped,
    )


def _minimize_lean(
    detect_and_remember, best, prey, fit, lb, ub, n, dim, iterations, variant, fads, p, rng, first_half, history,
    t_start, time_budget, target, evaluations,
) -> MPAResult:
    """The lean loop of `minimize`: one evaluation of the whole population per iteration."""
    if fit is None:
        prey, fit = detect_and_remember(prey)
    t = 0
    stopped = False
    while t < iterations:
        new = lean_move(prey, fit, best()[0], t, iterations, variant, fads, p, rng, lb, ub)
        prey, fit = detect_and_remember(new)
        t += 1
        history.append(best()[1])
        if target is not None and best()[1] <= target:
            stopped = t < iterations
            break
        if time_budget is not None and time.perf_counter() - t_start > time_budget:
            stopped = t < iterations
            break
    best_x, best_f = best()
    return MPAResult(best_x, best_f, history, evaluations(), t, time.perf_counter() - t_start, stopped)


def lean_move(
    prey: NDArray[np.float64],
    fit: NDArray[np.float64],
    best_x: NDArray[np.float64],
    t: int,
    iterations: int,
    variant: Variant,
    fads: float,
    p: float,
    rng: np.random.Generator,
    lb: NDArray[np.float64],
    ub: NDArray[np.float64],
) -> NDArray[np.float64]:
    """One lean MPA move of the population prey (N, D) with fitness fit (N,) and top predator
    best_x (D,) at iteration t of `iterations`: the phase update (eq 17, with the improved variant
    eq 22 every other iteration of the first third; eq 18; eq 19) followed by the FADs step
    (eq 20). The caller clamps, evaluates and applies the marine memory."""
    n, dim = prey.shape
    first_half = np.arange(n) < n // 2
    elite = np.broadcast_to(best_x, (n, dim))
    cf = (1 - t / iterations) ** (2 * t / iterations)
    r = rng.random((n, dim))
    if t < iterations / 3:
        if variant == "improved" and t % 2 == 1:
            new = _share_information(prey, fit, elite, t, iterations, rng, first_half)  # eq 22
        else:
            rb = rng.normal(size=(n, dim))
            new = prey + p * r * (rb * (elite - rb * prey))  # eq 17
    elif iterations / 3 < t < 2 * iterations / 3:  # eq 18
        rl = 0.05 * levy(rng, (n, dim))
        rb = rng.normal(size=(n, dim))
        new = np.where(first_half[:, None], prey + p * r * (rl * (elite - rl * prey)), elite + p * cf * (rb * (rb * elite - prey)))
    else:  # eq 19
        rl = 0.05 * levy(rng, (n, dim))
        new = elite + p * cf * (rl * (rl * elite - prey))
    if rng.random() < fads:  # eq 20 on the moved population, evaluated with it
        u = rng.random((n, dim)) < fads
        new = new + cf * ((lb + rng.random((n, dim)) * (ub - lb)) * u)
    else:
        rr = rng.random()
        new = new + (fads * (1 - rr) + rr) * (new[rng.permutation(n)] - new[rng.permutation(n)])
    return new


def _share_information(
    prey: NDArray[np.float64],
    fit: NDArray[np.float64],
    elite: NDArray[np.float64],
    t: int,
    iterations: int,
    rng: np.random.Generator,
    first_half: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Eq 22 for every individual but a random one and the worst, which stay where they are."""
    n, dim = prey.shape
    # m, n distinct and both different from i: draw offsets so that m = i + a, n = i + a + b (mod n)
    idx = np.arange(n)
    a = rng.integers(1, n - 1, size=n)
    b = rng.integers(1, n - a)
    m_idx = (idx + a) % n
    n_idx = (idx + a + b) % n
    diff = prey[m_idx] - prey[n_idx]
    fr = sharing_factor(t, iterations)
    r = rng.random((n, dim))
    shared = np.where(first_half[:, None], prey + fr * r * diff, prey + fr * r * (elite - prey + diff))
    keep = np.zeros(n, dtype=bool)
    keep[int(np.argmax(fit))] = True
    keep[int(rng.integers(n))] = True
    return np.where(keep[:, None], prey, shared)
