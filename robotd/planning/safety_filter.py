"""The safety filter: eq 14's avoidance term realised as a small OSQP quadratic program.

For this robot the wheel Jacobian is 2x2 and invertible, so the null-space projector of eq 14,
N0 = I - J⁺J, is zero and the literal law has no avoidance term. Instead, over the two wheel
speeds u = (v_L, v_R):

    minimise   |u - (u_ref + w_escape u_esc)|²
    subject to wheel speed and acceleration limits, v >= v_min (lower for an evasion backing up),
               ∇G_jk(p_j)ᵀ (ṗ_j(u) - v_k) >= -γ max(G_jk(p_j), 0)   for the nearest (point, obstacle) pairs

where p_j are the centres of the body's covering circles, ṗ_j(u) = L_j(θ) M u with
L_j = [[cos θ, -x_j sin θ], [sin θ, x_j cos θ]] and M the wheel Jacobian, v_k the obstacle's
velocity, and u_esc the wheel speeds that move the point nearest to an obstacle along ∇H at the
speed ξ(H) of eq 15. G = (D + 1)^(1/q) - 1 with q = 2 min(m, n) is the obstacle's gauge: zero where
D is, |p - c| / R - 1 for a circle, and, unlike D (the 2m-th power of a distance-like ratio, which
for a wall with m = 10 allowed an approach at a twentieth of the rate a metre away), of one order
in the distance for every shape. G is convex (a q-norm of convex terms), so G(p + ṗΔt) >=
G(p) + Δt ∇G·ṗ >= (1 - γΔt) G(p): with γΔt < 1 a one-step (Euler) prediction never takes a
positive G (and so D) below zero. Each constraint row is scaled to unit norm.

Eq 15 is implemented as printed: ξ(d) = v_esc / (1 + exp(-a (d - d0))) for d <= d0, else 0 (it is
at most v_esc / 2 and shrinks as d falls; the constraint, not ξ, is what keeps the robot out).
v_esc (table 1: 1.5 m/s) is clamped to the wheel-speed limit.

Non-finite input or an infeasible / unsolved QP means: brake at the wheel deceleration limit along
the current arc, and say why. Except where a moving obstacle makes the QP infeasible (it closes in
faster than the limits let the robot get away, so braking would only wait for it): then the command
within the wheel, acceleration and speed limits whose worst barrier constraint is least violated,
searched on a grid of the reachable wheel speeds (status "evading").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
from numpy.typing import ArrayLike
from scipy import sparse

from robotd.description import RobotParams

from .kinematics import body_points, wheel_to_twist_matrix
from .obstacles import FloatArray, ObstacleSet, pseudo_distance_and_gradient
from .params import SafetyFilterParams

_FEASIBILITY_TOL = 1e-5
_DEEPEN_TOL = 1e-6  # [1/s]: the rate at which G may fall anyway (a millionth of the margin per second)
_EVASION_GRID = 17  # wheel speeds per wheel searched for the least-violating command


def sigmoid_scaling(d: float, d0: float, a: float, v_max: float) -> float:
    """ξ(d) of eq 15 [m/s]."""
    if not d <= d0:
        return 0.0
    return v_max / (1.0 + math.exp(min(-a * (d - d0), 700.0)))


def brake(u_prev: ArrayLike, wheel_accel: float, dt: float) -> FloatArray:
    """Wheel speeds one period later when braking as hard as allowed, keeping the arc (both wheels
    scaled by the same factor)."""
    u = np.asarray(u_prev, dtype=float)
    if not np.all(np.isfinite(u)):
        return np.zeros(2)
    top = float(np.max(np.abs(u)))
    if top <= wheel_accel * dt:
        return np.zeros(2)
    return u * (1.0 - wheel_accel * dt / top)


@dataclass
class SafetyResult:
    """u: wheel speeds [m/s] to command; status: "passed" (QP solved, command unchanged within
    tolerance), "modified", "evading" (infeasible for a moving obstacle: the least-violating
    command), "braking"; reason: why it braked or evaded; xi: eq 15's value; h: min D."""

    u: FloatArray
    status: str
    reason: str
    xi: float
    h: float
    qp_ms: float
    active_constraints: int


class SafetyFilter:
    """One OSQP problem set up once; each call updates its data and solves (about 20 µs)."""

    def __init__(self, params: SafetyFilterParams, robot: RobotParams, period: float):
        self.params = params
        self.robot = robot
        self.period = period
        self.m_wheel = wheel_to_twist_matrix(robot.half_track)
        self.offsets = np.asarray(robot.circle_offsets)
        self.n_rows = 3 + params.max_constraints
        self._solver = osqp.OSQP()
        self._solver.setup(
            P=sparse.csc_matrix(2.0 * np.eye(2)),
            q=np.zeros(2),
            A=sparse.csc_matrix(np.ones((self.n_rows, 2))),
            l=np.full(self.n_rows, -np.inf),
            u=np.full(self.n_rows, np.inf),
            verbose=False,
            polishing=False,
            eps_abs=params.eps,
            check_termination=5,
            eps_rel=params.eps,
            max_iter=params.max_iter,
            warm_starting=True,
        )

    def filter(self, pose: ArrayLike, u_ref: ArrayLike, u_prev: ArrayLike, obstacles: ObstacleSet,
               v_min: float | None = None) -> SafetyResult:
        """pose (3,), u_ref: the planner's wheel speeds, u_prev: the last commanded wheel speeds,
        obstacles: inflated by the robot's circle radius + margin, at the current time; v_min
        [m/s]: a lower bound on v below robot.v_min for this command (an evasion that backs up)."""
        t0 = time.perf_counter()
        robot, prm = self.robot, self.params
        pose = np.asarray(pose, dtype=float)
        u_ref = np.asarray(u_ref, dtype=float)
        u_prev = np.asarray(u_prev, dtype=float)
        a_dt = robot.wheel_accel_max * self.period

        for name, arr in (("pose", pose), ("planner command", u_ref), ("previous command", u_prev)):
            if not np.all(np.isfinite(arr)):
                return self._brake(u_prev, f"non-finite {name}", math.nan, t0)
        if not obstacles.is_finite():
            return self._brake(u_prev, "non-finite obstacle data", math.nan, t0)

        A = np.zeros((self.n_rows, 2))
        lo = np.full(self.n_rows, -np.inf)
        hi = np.full(self.n_rows, np.inf)
        w_max = robot.wheel_speed_max
        A[0, 0] = A[1, 1] = 1.0
        for i in range(2):
            lo_i = max(-w_max, u_prev[i] - a_dt)
            hi_i = min(w_max, u_prev[i] + a_dt)
            if lo_i > hi_i:
                lo_i = hi_i = float(np.clip(u_prev[i], -w_max, w_max))
            lo[i], hi[i] = lo_i, hi_i
        A[2] = self.m_wheel[0]  # v = (v_L + v_R) / 2
        lo[2], hi[2] = robot.v_min if v_min is None else min(robot.v_min, v_min), robot.v_max

        h_min, xi, target = math.inf, 0.0, u_ref.copy()
        n_active, moving = 0, False
        if len(obstacles):
            pts = body_points(pose, self.offsets)  # (B, 2)
            d, g = pseudo_distance_and_gradient(pts, obstacles)  # (B, K), (B, K, 2)
            h_min = float(d.min())
            c, s = math.cos(pose[2]), math.sin(pose[2])
            # ṗ_j = L_j M u: rows (B, 2, 2)
            L = np.empty((len(self.offsets), 2, 2))
            L[:, 0, 0], L[:, 1, 0] = c, s
            L[:, 0, 1], L[:, 1, 1] = -self.offsets * s, self.offsets * c
            LM = L @ self.m_wheel
            # the barrier is the gauge G = F^(1/q) - 1 = (D + 1)^(1/q) - 1, q = 2 min(m, n): zero on
            # the surface like D, convex (a q-norm of convex terms), and distance-like (a circle's
            # is |p - c| / R - 1); D itself grows as the 2m-th power, so a constraint on D lets a
            # steep superquadric (a wall, m = 10) be approached at 1/20 of the rate at a metre
            q = 2.0 * np.min(obstacles.exponents, axis=1)  # (K,)
            f = np.maximum(d + 1.0, 1e-12)
            gauge = f ** (1.0 / q) - 1.0  # (B, K)
            flat = np.argsort(gauge, axis=None)[: prm.max_constraints]
            j, k = np.unravel_index(flat, d.shape)
            dgauge = g[j, k] * (f[j, k] ** (1.0 / q[k] - 1.0) / q[k])[:, None]  # ∇G (n, 2)
            rows = np.einsum("ni,nij->nj", dgauge, LM[j])
            # inside the margin already (G < 0): only forbid going deeper, so that standing still
            # stays feasible and the robot can work its way out; _DEEPEN_TOL before the rows are
            # scaled: a point whose motion barely changes G (along a straight wall inside its
            # margin) is not held still by the sign of a rounding error
            rhs = (-prm.gamma * np.maximum(gauge[j, k], 0.0) - _DEEPEN_TOL
                   + np.einsum("ni,ni->n", dgauge, obstacles.velocity[k]))
            # each row scaled to unit norm (the same half-plane), which keeps OSQP's data of one
            # size; rows that overflow belong to points far outside a steep shape: unconstrained
            with np.errstate(invalid="ignore", over="ignore"):
                norm = np.hypot(rows[:, 0], rows[:, 1])
                valid = np.isfinite(norm) & (norm > 0.0) & np.isfinite(rhs)
                scale = np.where(valid, 1.0 / np.where(valid, norm, 1.0), 0.0)
                rows = np.where(valid[:, None], rows * scale[:, None], 0.0)
                rhs = np.where(valid, rhs * scale, -np.inf)
            n_active = len(flat)
            moving = bool(np.any(obstacles.velocity[k] != 0.0))
            A[3 : 3 + n_active] = rows
            lo[3 : 3 + n_active] = rhs
            # escape push (eq 15) at the point nearest an obstacle, along ∇H
            xi = sigmoid_scaling(h_min, prm.d0, prm.a, min(prm.escape_speed, w_max))
            if xi > 0.0:
                jb, kb = j[0], k[0]
                grad = g[jb, kb]
                norm = float(np.hypot(*grad))
                if norm > 0:
                    u_esc = np.linalg.pinv(LM[jb]) @ (grad / norm * xi)
                    target = u_ref + prm.w_escape * u_esc

        self._solver.update(q=-2.0 * target, l=lo, u=hi, Ax=A.T.ravel())
        res = self._solver.solve(raise_error=False)
        status = res.info.status_val
        if status not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            if moving and status in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                                     osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
                u_evade = _least_violating(A[: 3 + n_active], lo[: 3 + n_active], hi[: 3 + n_active], target)
                if u_evade is not None:
                    return SafetyResult(u_evade, "evading", "QP infeasible: a moving obstacle closes in faster than "
                                        "the limits allow, least-violating command", xi, h_min,
                                        (time.perf_counter() - t0) * 1e3, n_active)
            return self._brake(u_prev, f"QP {res.info.status}", h_min, t0, xi)
        u = np.asarray(res.x, dtype=float)
        au = A @ u
        tol = _FEASIBILITY_TOL * (1.0 + np.abs(np.where(np.isfinite(lo), lo, 0.0)))
        if not np.all(np.isfinite(u)) or np.any(au < lo - tol) or np.any(au > hi + tol):
            return self._brake(u_prev, f"QP {res.info.status} but its solution violates the constraints", h_min, t0, xi)
        changed = bool(np.max(np.abs(u - u_ref)) > 1e-4)
        return SafetyResult(u, "modified" if changed else "passed", "", xi, h_min, (time.perf_counter() - t0) * 1e3, n_active)

    def _brake(self, u_prev: FloatArray, reason: str, h: float, t0: float, xi: float = 0.0) -> SafetyResult:
        u = brake(u_prev, self.robot.wheel_accel_max, self.period)
        return SafetyResult(u, "braking", reason, xi, h, (time.perf_counter() - t0) * 1e3, 0)


def _least_violating(A: FloatArray, lo: FloatArray, hi: FloatArray, target: FloatArray) -> FloatArray | None:
    """Wheel speeds within the box of rows 0 and 1 and the speed bounds of row 2 that maximise the
    smallest margin A_i u - lo_i of the barrier rows (3 on, unit-norm rows, so margins in one unit);
    of equals, the one nearest target. None when the speed bounds leave no grid point."""
    left, right = np.meshgrid(np.linspace(lo[0], hi[0], _EVASION_GRID), np.linspace(lo[1], hi[1], _EVASION_GRID))
    u = np.column_stack([left.ravel(), right.ravel()])
    v = u @ A[2]
    tol = _FEASIBILITY_TOL * (1.0 + abs(hi[2]) + abs(lo[2]))
    u = u[(v >= lo[2] - tol) & (v <= hi[2] + tol)]
    if u.shape[0] == 0 or A.shape[0] <= 3:
        return None
    margin = (u @ A[3:].T - lo[3:]).min(axis=1)
    best = np.flatnonzero(margin >= margin.max() - 1e-9)
    return np.asarray(u[best[np.argmin(np.sum((u[best] - target) ** 2, axis=1))]], dtype=float)
