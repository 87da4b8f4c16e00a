import math

import numpy as np
import pytest

from robotd.planning import mpa
from robotd.planning.mpa import levy, minimize, sharing_factor

DIM, AGENTS, ITERS = 30, 25, 500


def sphere(x):
    return (x**2).sum(axis=1)


def rastrigin(x):
    return (x**2 - 10 * np.cos(2 * np.pi * x)).sum(axis=1) + 10 * x.shape[1]


def ackley(x):
    d = x.shape[1]
    return -20 * np.exp(-0.2 * np.sqrt((x**2).sum(1) / d)) - np.exp(np.cos(2 * np.pi * x).sum(1) / d) + 20 + np.e


def reference_run(f, bound, seeds=3, variant="original"):
    lo, hi = -bound * np.ones(DIM), bound * np.ones(DIM)
    return [
        minimize(f, lo, hi, population=AGENTS, iterations=ITERS, variant=variant, fads=0.2, rng=np.random.default_rng(s)).best_f
        for s in range(seeds)
    ]


@pytest.mark.parametrize(
    "f, bound, limit",
    [(sphere, 100.0, 1e-18), (rastrigin, 5.12, 1e-8), (ackley, 32.0, 1e-9)],
    ids=["sphere", "rastrigin", "ackley"],
)
def test_original_reaches_the_reference_range(f, bound, limit):
    """MPA.m reaches sphere ~1e-22, Rastrigin 0, Ackley ~1e-12 (30-D, 25 agents, 500 iterations).
    A wrong phase, a missing marine memory or a broken Lévy generator misses these by orders."""
    best = reference_run(f, bound)
    assert np.mean(best) < limit


def test_two_evaluations_per_iteration_and_monotone_history():
    calls = []

    def f(x):
        calls.append(x.shape)
        return sphere(x)

    res = minimize(f, -np.ones(4), np.ones(4), population=10, iterations=30, variant="original", rng=np.random.default_rng(0))
    assert len(calls) == 60 and all(c == (10, 4) for c in calls)
    assert res.evaluations == 600
    assert len(res.history) == 30
    assert np.all(np.diff(res.history) <= 0)
    assert res.best_f == res.history[-1] == pytest.approx(sphere(res.best_x[None])[0])


def test_candidates_stay_inside_the_bounds():
    lo, hi = np.array([-1.0, 2.0, 0.0]), np.array([1.0, 3.0, 0.5])

    def f(x):
        assert np.all(x >= lo) and np.all(x <= hi)
        return ((x - 10) ** 2).sum(axis=1)  # optimum outside: pushes against the bounds

    res = minimize(f, lo, hi, population=12, iterations=40, rng=np.random.default_rng(1))
    assert res.best_x == pytest.approx(hi, abs=1e-6)


def test_seeded_runs_are_reproducible_and_warm_start_is_used():
    a = minimize(sphere, -5 * np.ones(3), 5 * np.ones(3), population=8, iterations=10, rng=np.random.default_rng(7))
    b = minimize(sphere, -5 * np.ones(3), 5 * np.ones(3), population=8, iterations=10, rng=np.random.default_rng(7))
    assert a.best_f == b.best_f and np.array_equal(a.best_x, b.best_x)
    w = minimize(sphere, -5 * np.ones(3), 5 * np.ones(3), population=8, iterations=1, rng=np.random.default_rng(7), initial=np.zeros((1, 3)))
    assert w.best_f == 0.0


def test_non_finite_fitness_is_worst_and_budget_stops_early():
    def f(x):
        out = sphere(x)
        out[0] = np.nan
        return out

    res = minimize(f, -np.ones(2), np.ones(2), population=6, iterations=5, rng=np.random.default_rng(0))
    assert math.isfinite(res.best_f)
    quick = minimize(sphere, -np.ones(2), np.ones(2), population=6, iterations=10**6, time_budget=0.01, rng=np.random.default_rng(0))
    assert quick.stopped_early and quick.iterations < 10**6


def test_levy_mantegna():
    # σ_u = [Γ(1+β) sin(πβ/2) / (Γ((1+β)/2) β 2^((β-1)/2))]^(1/β) = 0.696575... for β = 1.5
    num = math.gamma(2.5) * math.sin(0.75 * math.pi)
    den = math.gamma(1.25) * 1.5 * 2**0.25
    assert (num / den) ** (1 / 1.5) == pytest.approx(0.6965745, abs=1e-6)
    z = levy(np.random.default_rng(0), (200_000,))
    # heavy tail with index β: Hill estimator over the top 1 %
    a = np.sort(np.abs(z))[::-1]
    k = 2000
    hill = 1.0 / np.mean(np.log(a[:k] / a[k]))
    assert hill == pytest.approx(1.5, abs=0.15)
    assert np.median(np.abs(z)) == pytest.approx(0.70, abs=0.1)


def test_sharing_factor_as_printed():
    # f_r = 0.5 (sin(2π 0.25 t) t/T + 1), T = 10
    assert [sharing_factor(t, 10) for t in range(5)] == pytest.approx([0.5, 0.55, 0.5, 0.35, 0.5])


def test_information_sharing_update_eq22():
    rng = np.random.default_rng(3)
    n, d = 8, 3
    prey = rng.normal(size=(n, d))
    fit = np.arange(n, dtype=float)  # individual 7 is the worst
    elite = np.broadcast_to(prey[0], (n, d))
    first_half = np.arange(n) < n // 2
    out = mpa._share_information(prey, fit, elite, 1, 10, rng, first_half)
    kept = np.all(out == prey, axis=1)
    assert kept[7]  # the worst stays
    assert 1 <= kept.sum() <= 2  # and one random individual
    # every other row moved by f_r R (P_m - P_n) (+ E - P_i for the second half), |R| <= 1
    fr = sharing_factor(1, 10)
    spread = np.abs(prey[:, None, :] - prey[None, :, :]).max(axis=(0, 1))
    for i in np.flatnonzero(~kept):
        step = out[i] - prey[i]
        bound = fr * (spread + (0 if first_half[i] else np.abs(elite[i] - prey[i])))
        assert np.all(np.abs(step) <= bound + 1e-12)
        assert np.any(step != 0)


def test_improved_adds_one_evaluation_per_iteration_in_the_first_third():
    calls = []

    def f(x):
        calls.append(1)
        return sphere(x)

    res = minimize(f, -np.ones(3), np.ones(3), population=6, iterations=12, variant="improved", rng=np.random.default_rng(0))
    assert len(calls) == 2 * 12 + 4  # t = 0..3 are below T/3 = 4
    assert res.evaluations == 6 * len(calls)


@pytest.mark.parametrize("f, bound, limit", [(sphere, 100.0, 1e-18), (rastrigin, 5.12, 1e-8), (ackley, 32.0, 1e-9)],
                         ids=["sphere", "rastrigin", "ackley"])
def test_improved_reaches_the_reference_range_at_the_reference_budget(f, bound, limit):
    """At equal numbers of fitness evaluations (not equal iterations: eq 22 adds an evaluated
    step in the first third, 7/3 population evaluations per iteration instead of 2), the improved
    variant still reaches the reference's range. Whether it converges further is measured, not
    asserted (robotd-bench mpa-budget): at equal budget it does not."""
    lo, hi = -bound * np.ones(DIM), bound * np.ones(DIM)
    iterations = int(ITERS * 2 / (7 / 3))
    runs = [
        minimize(f, lo, hi, population=AGENTS, iterations=iterations, variant="improved", fads=0.2, rng=np.random.default_rng(s))
        for s in range(3)
    ]
    assert all(r.evaluations <= 2 * ITERS * AGENTS + AGENTS for r in runs)
    assert np.mean([r.best_f for r in runs]) < limit


def test_improved_variant_runs_and_converges():
    res = minimize(sphere, -10 * np.ones(5), 10 * np.ones(5), population=20, iterations=200, variant="improved", rng=np.random.default_rng(0))
    assert res.best_f < 1e-6


def test_rejects_bad_arguments():
    with pytest.raises(ValueError):
        minimize(sphere, [0, 0], [1, 1], variant="fast")
    with pytest.raises(ValueError):
        minimize(sphere, [1, 1], [0, 0])
    with pytest.raises(ValueError):
        minimize(sphere, [0, 0], [1, 1], population=3)


def literal_mpa_m(f, lb, ub, n, iters, seed, fads=0.2, P=0.5):
    """A line-by-line transcription of the reference MPA.m (element loops, per-row fitness), drawing
    its random numbers in the same order as robotd's vectorised implementation."""
    rng = np.random.default_rng(seed)
    d = len(lb)
    prey = lb + rng.random((n, d)) * (ub - lb)
    top_fit, top_pos = np.inf, np.zeros(d)
    fit_old = prey_old = None
    fitness = np.zeros(n)
    curve = []

    def detect(prey):
        nonlocal top_fit, top_pos
        for i in range(n):
            prey[i] = np.minimum(np.maximum(prey[i], lb), ub)
            fitness[i] = f(prey[i][None])[0]
            if fitness[i] < top_fit:
                top_fit, top_pos = fitness[i], prey[i].copy()

    def memory(prey):
        nonlocal fit_old, prey_old
        if fit_old is None:
            fit_old, prey_old = fitness.copy(), prey.copy()
        for i in range(n):
            if fit_old[i] < fitness[i]:
                prey[i], fitness[i] = prey_old[i], fit_old[i]
        fit_old, prey_old = fitness.copy(), prey.copy()

    for it in range(iters):
        detect(prey)
        memory(prey)
        elite = np.tile(top_pos, (n, 1))
        cf = (1 - it / iters) ** (2 * it / iters)
        sigma = (math.gamma(2.5) * math.sin(math.pi * 0.75) / (math.gamma(1.25) * 1.5 * 2 ** 0.25)) ** (1 / 1.5)
        u = rng.normal(0.0, sigma, (n, d))
        v = rng.normal(0.0, 1.0, (n, d))
        rl = 0.05 * u / np.abs(v) ** (1 / 1.5)
        rb = rng.normal(size=(n, d))
        rr = rng.random((n, d))
        for i in range(n):
            for j in range(d):
                R = rr[i, j]
                if it < iters / 3:
                    step = rb[i, j] * (elite[i, j] - rb[i, j] * prey[i, j])
                    prey[i, j] = prey[i, j] + P * R * step
                elif iters / 3 < it < 2 * iters / 3:
                    if i + 1 > n / 2:  # MATLAB's 1-based i > N/2
                        step = rb[i, j] * (rb[i, j] * elite[i, j] - prey[i, j])
                        prey[i, j] = elite[i, j] + P * cf * step
                    else:
                        step = rl[i, j] * (elite[i, j] - rl[i, j] * prey[i, j])
                        prey[i, j] = prey[i, j] + P * R * step
                else:
                    step = rl[i, j] * (rl[i, j] * elite[i, j] - prey[i, j])
                    prey[i, j] = elite[i, j] + P * cf * step
        detect(prey)
        memory(prey)
        if rng.random() < fads:
            U = rng.random((n, d)) < fads
            prey = prey + cf * ((lb + rng.random((n, d)) * (ub - lb)) * U)
        else:
            r = rng.random()
            prey = prey + (fads * (1 - r) + r) * (prey[rng.permutation(n)] - prey[rng.permutation(n)])
        curve.append(top_fit)
    return top_fit, top_pos, curve


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_original_matches_a_literal_transcription_of_mpa_m(seed):
    """Every phase (with the strict boundaries: T = 12 puts t = 4 and t = 8 in the last branch),
    the marine memory, the Lévy steps and the FADs step, against an element-wise transcription."""
    lb, ub = -5.0 * np.ones(4), 5.0 * np.ones(4)
    shifted = lambda x: ((x - 1.234) ** 2).sum(axis=1) + np.abs(x).sum(axis=1)  # noqa: E731
    ref_f, ref_x, ref_curve = literal_mpa_m(shifted, lb, ub, 7, 12, seed)
    res = minimize(shifted, lb, ub, population=7, iterations=12, variant="original", fads=0.2, rng=np.random.default_rng(seed))
    assert res.best_f == pytest.approx(ref_f, rel=1e-12)
    assert res.best_x == pytest.approx(ref_x, rel=1e-12)
    assert res.history == pytest.approx(ref_curve, rel=1e-12)
