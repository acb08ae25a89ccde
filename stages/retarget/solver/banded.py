"""Backend ``banded``: the window NLP by augmented Lagrangian on the banded Gauss-Newton system.

The retargeting NLP of one window (``ipopt.py`` states it for IPOPT) has a very particular
structure: every non-linear term belongs to one frame (keypoint tracking, ground heights)
or to two consecutive frames (stance feet), and the rest is linear in neighbouring
frames (accelerations, velocity limits). With the variables ordered frame after frame,
the Gauss-Newton Hessian of any penalty of these terms is a symmetric BAND matrix of
half-bandwidth ``2 nx`` (the acceleration couples frame t with t + 2). LAPACK's banded
Cholesky factorises it in ``O(W nx^3)``: about 8x fewer operations than MUMPS spends on
IPOPT's augmented KKT system, with no symbolic analysis and no Python per frame.

Constraints are kept hard by an augmented Lagrangian (method of multipliers), solved by
Levenberg-Marquardt steps on the banded system:

* inequalities ``c(x) >= 0`` (joint position limits, joint velocity limits, ground
  heights of the foot collision points and limb points) enter as
  ``(max(0, mu - rho c)^2 - mu^2) / (2 rho)``: a constraint far from active contributes
  nothing (not even a matrix entry: screening is automatic), an active one a stiff
  quadratic whose multiplier ``mu`` is updated after every accepted step, so the
  violation goes to zero instead of to ``force / rho``;
* equalities ``e(x) = 0`` (stance foot fixed horizontally between contact frames) enter
  as ``mu e + rho e^2 / 2``;
* the self-collision distances (``selfcollision.py``, when the window has that model) are
  inequalities of the same kind on an active set of (frame, pair) rows found by MuJoCo's
  narrow phase, re-evaluated at every trial point (``SelfCollisionModel.update``), and a
  window converges only when the exact distances hold. They are per frame: the band is
  unchanged;
* any further families (``families.BandedFamily``: e.g. the ZMP family of ``dynamics:
  zmp``, ``zmp_banded.ZmpFamily``) give rows by frame groups, inequalities and
  equalities of the same two kinds with their own multipliers; a family whose groups span
  three frames (central-difference accelerations) couples frames t and t + 2 by whole
  blocks, so the band's half-width grows from ``2 nx`` to ``3 nx - 1`` for its windows.

Each iteration is one evaluation of the fused compiled per-frame function over the window
(``compiled.evaluate_full``), one band assembly (block writes through strided views of
LAPACK's lower band storage, ``_Band``, into buffers allocated once per window) and one
banded Cholesky (``dpbtrf`` in place); a rejected step only re-factorises with more
damping. The
iteration stops when every constraint is satisfied within ``tol_*`` and the merit no
longer decreases by more than ``ftol`` relatively.
"""

from __future__ import annotations

import time
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import as_strided
from scipy.linalg import lapack

from stages.retarget.compiled import evaluate_full
from stages.retarget.frame_model import FrameModel
from stages.retarget.solver.families import EQUALITY, INEQUALITY, BandedFamily, Rows
from stages.retarget.solver.problem import CONVERGED, MAX_ITER, STALLED, Window, WindowInfo
from stages.retarget.solver.selfcollision import Linearisation


class Options(NamedTuple):
    """Penalties, tolerances and iteration limits of the banded solver.

    Penalties are per squared constraint unit (m for ground and stance, rad for limits);
    they are ~1e3 times the largest Gauss-Newton curvature of the tracking cost, so one
    multiplier update removes most of a violation.
    """

    rho_ground: float = 1e6
    rho_stance: float = 1e7
    rho_velocity: float = 1e5
    rho_bounds: float = 1e5
    rho_self: float = 1e6
    rho_family: float = 1.0  # x each extra family's own rho (families.py)
    tol_ground_m: float = 1e-3  # the stage lifts the base by what is left (solve.py)
    tol_stance_m: float = 1e-4  # per frame; the stance phases' slide is checked after the solve
    tol_velocity_ratio: float = 3e-3  # of each joint's limit, as the velocity family measures it
    tol_bounds_rad: float = 1e-4
    tol_self_m: float = 1e-3  # exact distances, re-measured by MuJoCo
    ftol: float = 2e-3  # x sqrt(target rho / rho) while the penalties are soft
    rho_start: float = 1e-2  # first penalties = rho_* x rho_start
    rho_start_carried: float = 1e-1  # the same when multipliers come from the last window
    # Factorisations per step to settle the model's active set: a banded Cholesky is most
    # of an iteration's cost, and what one round misses the next step catches.
    active_rounds: int = 2
    # The same with a dynamics family: its rows (ZMP inside the support polygon) move by
    # whole centimetres per millimetre of acceleration, so a step activates many rows the
    # model did not have; settling them here costs fewer factorisations than the steps a
    # stale active set rejects (kinodynamic_bench: 116 -> 14 iterations on a goose step).
    active_rounds_family: int = 4
    # With extra families, first solve the window without them (the kinematic NLP: a
    # narrower band, a few iterations) and start the full NLP from its solution, whose
    # tracking is already settled: the dynamics rows then move the motion only where
    # they must.
    kinematic_start: bool = True
    step_tol: float = 1e-4  # rad or m: an inner step this small has converged
    max_iter: int = 80
    damping: float = 1e-3
    damping_min: float = 1e-3  # LM floor: weakly determined joints (head, wrists) stay put


class Multipliers(NamedTuple):
    """Augmented-Lagrangian multipliers of one window (>= 0 for inequalities)."""

    ground: np.ndarray  # (W, n_ground)
    vel_hi: np.ndarray  # (W - 1, n_joint)
    vel_lo: np.ndarray
    bnd_lo: np.ndarray  # (W, nx)
    bnd_hi: np.ndarray
    stance: np.ndarray  # (W - 1, 4)
    self_collision: np.ndarray  # (W, n_pairs) per candidate pair of selfcollision.py
    family: tuple[np.ndarray, ...] = ()  # (W - span + 1, m) per extra family (families.py)

    @classmethod
    def zeros(
        cls,
        w: int,
        nx: int,
        n_ground: int,
        n_pairs: int = 0,
        families: tuple[BandedFamily, ...] = (),
    ) -> Multipliers:
        nj = nx - 6
        z = np.zeros
        fam = tuple(z((max(w - f.span + 1, 0), f.m)) for f in families)
        return cls(z((w, n_ground)), z((w - 1, nj)), z((w - 1, nj)), z((w, nx)), z((w, nx)),
                   z((w - 1, 4)), z((w, n_pairs)), fam)  # fmt: skip


class Info(NamedTuple):
    """What the solver did on one window."""

    iterations: int
    factorizations: int
    converged: bool
    seconds: float
    max_violation: dict[str, float]
    stalled: bool = False  # the last iteration accepted no step


class _Eval(NamedTuple):
    r: np.ndarray  # (W, nr)
    H: np.ndarray  # (W, nx, nx) upper triangles of the symmetric Gauss-Newton blocks
    grad: np.ndarray  # (W, nx)
    g: np.ndarray  # (W, ng)
    Jg: np.ndarray  # (W, ng, nx)
    F: np.ndarray  # (W, 4)
    JF: np.ndarray  # (W, 4, nx)
    fam: tuple[Rows, ...] = ()  # the extra families' rows, held frames masked


def _evaluate(
    fm: FrameModel, X: np.ndarray, pr: Window, families: tuple[BandedFamily, ...] = ()
) -> _Eval:
    r, H, grad, g, Jg, F, JF = evaluate_full(fm, X, pr.P)
    fam = tuple(_masked(f.rows(X, pr), f.span, pr) for f in families)
    return _Eval(r[:, :, 0], H, grad[:, :, 0], g[:, :, 0], Jg, F[:, :, 0], JF, fam)


def _masked(rows: Rows, span: int, pr: Window) -> Rows:
    """Rows with no derivative in held frames; groups of held frames only are absent."""
    w = len(rows.c) + span - 1
    free = np.ones(w, bool)
    free[: pr.n_fixed] = False
    free[w - pr.n_fixed_tail :] = False
    if not len(rows.c):
        return rows
    groups = np.lib.stride_tricks.sliding_window_view(free, span)  # (R, span)
    J = rows.J * groups[:, None, :, None]
    kind = np.where(groups.any(axis=1)[:, None], rows.kind, 0)
    return Rows(rows.c, J, kind)


def _half_width(nx: int, families: tuple[BandedFamily, ...]) -> int:
    """Band half-width: accelerations couple frames t and t + 2 by their diagonals only
    (``2 nx``); a family of groups of three frames couples them by whole blocks."""
    if any(f.span > 3 for f in families):
        raise ValueError("banded: a constraint family couples at most 3 frames")
    return 3 * nx - 1 if any(f.span == 3 for f in families) else 2 * nx


class _Band:
    """A symmetric (W nx)-square matrix of half-bandwidth u (``2 nx``, or ``3 nx - 1`` with a
    three-frame family) in LAPACK's upper band storage, with views of its blocks (allocated
    once per window, refilled every iteration).

    ``cols[c, k]`` is entry (c - u + k, c): the C-ordered (W nx, u + 1) buffer is the
    F-ordered (u + 1, W nx) array ``dpbtrf`` factorises in place. In that buffer entry
    (r, c), r <= c, sits at ``c u + r + u``, so a block of the matrix is a plain strided
    view:

    * ``diag_blocks[t, j, i]`` is entry (t nx + i, t nx + j): frame t's diagonal block,
      exact where i <= j. Its entries i > j alias band entries of the (t - 2, t) block, so
      only lower-triangular blocks (zeros above) may be ADDED through it: the column-major
      upper triangles the compiled functions return, as they are in memory;
    * ``next_blocks[t, j, i]`` is entry (t nx + i, (t + 1) nx + j): the transposed (t, t + 1)
      block;
    * ``second_blocks[t, j, i]`` (``u >= 3 nx - 1`` only) is entry (t nx + i, (t + 2) nx + j);
    * ``diag``, ``next_diag``, ``second_diag``: the diagonals of the (t, t), (t, t + 1) and
      (t, t + 2) blocks, (W, nx), (W - 1, nx) and (W - 2, nx).
    """

    def __init__(self, w: int, nx: int, u: int | None = None) -> None:
        u = 2 * nx if u is None else u
        self.w, self.nx, self.u = w, nx, u
        self.buf = np.zeros(w * nx * (u + 1))
        self.cols = self.buf.reshape(w * nx, u + 1)
        e, frame = self.buf.itemsize, nx * (u + 1)  # frame: buffer length of nx columns
        blocks, diags = (frame * e, u * e, e), (frame * e, (u + 1) * e)
        view = lambda at, shape, strides: as_strided(self.buf[at:], shape, strides, writeable=True)  # noqa: E731
        w1, w2 = max(w - 1, 0), max(w - 2, 0)
        self.diag_blocks = view(u, (w, nx, nx), blocks)
        self.next_blocks = view(nx * u + u, (w1, nx, nx), blocks)
        self.diag = view(u, (w, nx), diags)
        self.next_diag = view(nx * u + u, (w1, nx), diags)
        self.second_diag = view(2 * nx * u + u, (w2, nx), diags)
        if u >= 3 * nx - 1:
            self.second_blocks = view(2 * nx * u + u, (w2, nx, nx), blocks)

    def hold(self, k: int, f: int) -> None:
        """Frames before ``k`` and from ``f`` on become identity rows with no coupling."""
        nx, u = self.nx, self.u
        if k:
            self.cols[: k * nx] = 0.0
            c = np.arange(k * nx, min(k * nx + u, len(self.cols)))
            reach = np.arange(u + 1)[None, :] < (u + k * nx - c)[:, None]  # rows < k nx
            self.cols[c[0] : c[-1] + 1][reach] = 0.0
            self.diag[:k] = 1.0
        if f < self.w:
            self.cols[f * nx :] = 0.0
            self.diag[f:] = 1.0

    def factor_solve(self, rhs: np.ndarray) -> np.ndarray | None:
        """Solve (this matrix) x = rhs by banded Cholesky, destroying the band; None if the
        matrix is not positive definite."""
        c, info = lapack.dpbtrf(self.cols.T, lower=0, overwrite_ab=1)
        if info != 0:
            return None
        x, info = lapack.dpbtrs(c, rhs.reshape(-1, 1), lower=0)
        return x[:, 0] if info == 0 else None

    def dense(self) -> np.ndarray:
        """The full symmetric matrix (tests)."""
        n, u = self.cols.shape[0], self.cols.shape[1] - 1
        M = np.zeros((n, n))
        for k in range(u + 1):
            c = np.arange(max(u - k, 0), n)
            M[c - u + k, c] = self.cols[c, k]
        return np.triu(M) + np.triu(M, 1).T


@lru_cache(maxsize=4)
def _lower_mask(nx: int) -> np.ndarray:
    """(nx, nx) 1.0 on and below the diagonal: a symmetric block as ``diag_blocks`` adds it."""
    return np.tril(np.ones((nx, nx)))


def _transposed(J: np.ndarray) -> np.ndarray:
    """(n, k, m) -> (n, m, k) C-contiguous (stacked products with it run on BLAS)."""
    return np.ascontiguousarray(J.transpose(0, 2, 1))


def _per_frame_sum(t: np.ndarray, v: np.ndarray, w: int) -> np.ndarray:
    """(w, n) sums of the rows v (R, n) by their frame t (R,), sorted."""
    out = np.zeros((w, v.shape[1]))
    fr, start = np.unique(t, return_index=True)
    out[fr] = np.add.reduceat(v, start, axis=0)
    return out


def _frame_grams(t: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frames of the rows J (R, nx) (frame t, sorted) and each frame's J^T J: the rows
    of each frame packed into a zero-padded (frames, most rows, nx) stack, so the products
    are as small as the frames' active rows."""
    fr, start, count = np.unique(t, return_index=True, return_counts=True)
    per_frame = np.zeros((len(fr), count.max(), J.shape[1]))
    per_frame[np.repeat(np.arange(len(fr)), count), np.arange(len(t)) - np.repeat(start, count)] = J
    return fr, _transposed(per_frame) @ per_frame


def _penalty(mu: np.ndarray, c: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Multiplier estimate max(0, mu - rho c) and the merit term of ``c >= 0`` per row."""
    pi = np.maximum(0.0, mu - rho * c)
    return pi, (pi * pi - mu * mu).sum(axis=1) / (2.0 * rho)


class _Terms(NamedTuple):
    phi: float
    c: tuple[np.ndarray, ...]  # inequality values (ground, vel_hi, vel_lo, bnd_lo, bnd_hi) >= 0
    pi: tuple[np.ndarray, ...]  # their multiplier estimates max(0, mu - rho c)
    pi_e: np.ndarray  # stance multiplier estimates mu + rho e (masked)
    A: np.ndarray  # (W-2, nx) scaled accelerations
    violation: dict[str, float]
    local: np.ndarray  # (W,) the merit split by frame (coupling terms on their later frame)
    c_self: np.ndarray  # (R,) linearised self-collision rows (``Linearisation``) >= 0
    pi_self: np.ndarray  # (R,) their multiplier estimates
    fmu: tuple[np.ndarray, ...] = ()  # per extra family: multiplier estimates (the update)


def _rhos(o: Options) -> tuple[float, ...]:
    return (o.rho_ground, o.rho_velocity, o.rho_velocity, o.rho_bounds, o.rho_bounds)


def _family_terms(
    rows: Rows, mu: np.ndarray, rho: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(multiplier estimate, merit per group, violation per group) of one extra family:
    ``c >= 0`` as the built-in inequalities, ``c = 0`` as the stance rows."""
    ineq, eq = rows.kind == INEQUALITY, rows.kind == EQUALITY
    pi = np.where(ineq, np.maximum(0.0, mu - rho * rows.c), 0.0)
    pe = np.where(eq, mu + rho * rows.c, 0.0)
    m_in = np.where(ineq, mu, 0.0)
    part = np.where(ineq, (pi * pi - m_in * m_in) / (2.0 * rho), 0.0)
    part += np.where(eq, (mu + 0.5 * rho * rows.c) * rows.c, 0.0)
    viol = np.where(ineq, np.maximum(0.0, -rows.c), 0.0) + np.where(eq, np.abs(rows.c), 0.0)
    return pe + pi, part.sum(axis=1), viol.max(axis=1, initial=0.0)


def _terms(
    X: np.ndarray,
    ev: _Eval,
    pr: Window,
    mu: Multipliers,
    o: Options,
    lin: Linearisation | None = None,
    families: tuple[BandedFamily, ...] = (),
) -> _Terms:
    """Merit value, constraint values, multiplier estimates and violations at X (``lin``:
    the self-collision rows, none when the family is off; ``families``: the extra ones)."""
    lin = lin if lin is not None else Linearisation.empty(X)
    A = pr.s_acc * (X[:-2] - 2.0 * X[1:-1] + X[2:]) if len(X) > 2 else np.zeros((0, X.shape[1]))
    local = 0.5 * np.einsum("ti,ti->t", ev.r, ev.r)
    if len(X) > 2:
        local[2:] += 0.5 * np.einsum("ti,ti->t", A, A)
    dv = X[1:, 6:] - X[:-1, 6:]
    c = (ev.g - pr.ground_lower_m, pr.vmax - dv, pr.vmax + dv, X - pr.lower, pr.upper - X)
    pis = []
    for m, ci, rho in zip(mu[:5], c, _rhos(o)):
        pi, part = _penalty(m, ci, rho)
        pis.append(pi)
        local[len(X) - len(part) :] += part
    mask = np.repeat(pr.stance, 2, axis=1).astype(float)
    e = (ev.F[1:] - ev.F[:-1]) * mask
    pi_e = (mu.stance + o.rho_stance * e) * mask
    local[1:] += np.einsum("ti,ti->t", mu.stance + 0.5 * o.rho_stance * e, e)
    c_self = lin.values(X)
    mu_self = mu.self_collision[lin.frame, lin.pair]
    pi_self = np.maximum(0.0, mu_self - o.rho_self * c_self)
    local += np.bincount(lin.frame, (pi_self**2 - mu_self**2) / (2.0 * o.rho_self), len(X))
    fmu, fviol = [], {}
    for fam, rows, m in zip(families, ev.fam, mu.family):
        est, part, v = _family_terms(rows, m, fam.rho * o.rho_family)
        local[fam.span // 2 : fam.span // 2 + len(part)] += part  # on the group's centre
        fmu.append(est)
        fviol[fam.key] = float(v.max(initial=0.0))  # groups of held frames are absent
    phi = float(local.sum())
    k, k1 = pr.n_fixed, max(pr.n_fixed - 1, 0)
    f = len(X) - pr.n_fixed_tail  # frames [k, f) are free; pairs [k - 1, f) touch one
    neg = lambda v: float(max(0.0, -v.min())) if v.size else 0.0  # noqa: E731
    viol = {
        "ground_m": neg(c[0][k:f]),
        "velocity_ratio": max(neg(c[1][k1:f] / pr.vmax), neg(c[2][k1:f] / pr.vmax)),
        "bounds_rad": max(neg(c[3][k:f]), neg(c[4][k:f])),
        "stance_m": float(np.abs(e[k1:f]).max()) if e[k1:f].size else 0.0,
        "self_m": neg(c_self[(lin.frame >= k) & (lin.frame < f)]),
        **fviol,
    }
    return _Terms(phi, c, tuple(pis), pi_e, A, viol, local, c_self, pi_self, tuple(fmu))


def _base_system(
    ev: _Eval, tm: _Terms, pr: Window, o: Options, band: _Band
) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (W, nx), damping scale (W, nx) and, written into ``band``, the matrix of
    everything but the inequality constraints: tracking (Gauss-Newton blocks),
    accelerations, stance."""
    w, nx = ev.grad.shape
    G = ev.grad.copy()
    D = ev.H.transpose(0, 2, 1)  # the column-major upper triangles, as in memory
    scale = np.einsum("tii->ti", D).copy()  # damping scale: curvature of the cost alone
    cross = None  # the stance rows' (t, t + 1) blocks, transposed
    if w > 1 and pr.stance.any():  # stance: e = F(t+1) - F(t) on the masked rows
        # Every frame pair at once (slices, no gather): pairs out of stance have zero rows.
        m = np.repeat(pr.stance, 2, axis=1)[:, :, None].astype(float)
        Ja, Jb = ev.JF[:-1] * m, ev.JF[1:] * m
        pe = tm.pi_e[:, None, :]
        G[1:] += (pe @ Jb)[:, 0]
        G[:-1] -= (pe @ Ja)[:, 0]
        rho = o.rho_stance
        # Contiguous transposes: numpy's stacked matmul with an inner size of 4 is ~8x
        # slower on a transposed view than on a copy.
        JaT, JbT = _transposed(Ja), _transposed(Jb)
        S = np.zeros((w, nx, nx))
        S[:-1] = JaT @ Ja
        S[1:] += JbT @ Jb
        D = D + S * (rho * _lower_mask(nx))
        cross = rho * (JbT @ Ja)
    band.buf[:] = 0.0
    band.diag_blocks += D
    if cross is not None:
        band.next_blocks -= cross
    if w > 2:  # accelerations
        sA = pr.s_acc * tm.A
        G[:-2] += sA
        G[1:-1] -= 2.0 * sA
        G[2:] += sA
        s2 = pr.s_acc**2
        d0 = np.zeros((w, nx))
        d0[:-2] += s2
        d0[1:-1] += 4.0 * s2
        d0[2:] += s2
        scale = scale + d0
        band.diag += d0
        band.next_diag[:-1] -= 2.0 * s2
        band.next_diag[1:] -= 2.0 * s2
        band.second_diag += s2
    k, f = pr.n_fixed, w - pr.n_fixed_tail
    G[:k] = 0.0  # held frames: identity rows, zero gradient
    G[f:] = 0.0
    scale[:k] = 0.0
    scale[f:] = 0.0
    band.hold(k, f)
    return G, scale


def _with_inequalities(
    G: np.ndarray,
    band: _Band,
    act: tuple[np.ndarray, ...],
    tm: _Terms,
    ev: _Eval,
    mu: Multipliers,
    pr: Window,
    o: Options,
    act_self: tuple[Linearisation, np.ndarray] | None = None,
    families: tuple[BandedFamily, ...] = (),
) -> np.ndarray:
    """Gradient, and in ``band`` (a copy of the base system) the matrix, with the quadratic
    model of the inequalities marked in ``act`` (the five built-in families, then one mask
    per extra family): ``(mu - rho (c + dc/dx dx))^2 / (2 rho)``, i.e. gradient
    ``-(mu - rho c) dc/dx`` and curvature ``rho dc/dx^T dc/dx``, and of the extra families'
    equalities; ``act_self``: the self-collision rows and which of them are in the model."""
    w, nx = G.shape
    k = pr.n_fixed
    G = G.copy()
    for fam, rows, m, a in zip(families, ev.fam, mu.family, act[5:]):
        _add_family(G, band, rows, m, a, fam.rho * o.rho_family)
    q = [np.where(a, m - rho * c, 0.0) for m, c, rho, a in zip(mu[:5], tm.c, _rhos(o), act)]
    # Ground rows: each frame's active rows.
    ag = act[0].copy()
    f = w - pr.n_fixed_tail
    ag[:k] = False
    ag[f:] = False
    t, point = np.nonzero(ag)  # sorted by frame
    if t.size:
        G -= _per_frame_sum(t, q[0][t, point, None] * ev.Jg[t, point], w)
        fr, JtJ = _frame_grams(t, ev.Jg[t, point])
        band.diag_blocks[fr] += JtJ * (o.rho_ground * _lower_mask(nx))
    # Self-collision rows: per frame, like the ground rows.
    lin, a_self = act_self or (Linearisation.empty(G), np.zeros(0, bool))
    rows = np.flatnonzero(a_self & (lin.frame >= k) & (lin.frame < f))
    if rows.size:
        t = lin.frame[rows]  # sorted
        J = lin.J[rows]
        q_self = mu.self_collision[t, lin.pair[rows]] - o.rho_self * tm.c_self[rows]
        G -= _per_frame_sum(t, q_self[:, None] * J, w)
        fr, JtJ = _frame_grams(t, J)
        band.diag_blocks[fr] += JtJ * (o.rho_self * _lower_mask(nx))
    # Velocity limits (joints): c = vmax -+ (x[t+1] - x[t]).
    pv = q[1] - q[2]
    G[1:, 6:] += pv
    G[:-1, 6:] -= pv
    av = o.rho_velocity * (act[1].astype(float) + act[2])
    band.diag[1:, 6:] += av
    band.diag[:-1, 6:] += av
    band.next_diag[:, 6:] -= av
    # Bounds.
    G += q[4] - q[3]
    band.diag += o.rho_bounds * (act[3].astype(float) + act[4])
    if k:
        G[:k] = 0.0
        band.diag[:k] = 1.0
        band.next_diag[:k] = 0.0
    if f < w:
        G[f:] = 0.0
        band.diag[f:] = 1.0
        band.next_diag[f - 1 :] = 0.0
    return G


def _add_family(
    G: np.ndarray, band: _Band, rows: Rows, mu: np.ndarray, act: np.ndarray, rho: float
) -> None:
    """The quadratic model of one extra family, in place: its equality rows, and its
    inequality rows marked in ``act``; group r's block (a, b) couples frames r + a, r + b.
    Only the rows in the model enter the curvature: each group's, packed to the most any
    group has (a few of ``m``)."""
    n_groups, m, span, nx = rows.J.shape
    if not n_groups:
        return
    eq = rows.kind == EQUALITY
    on_rows = eq | (act & (rows.kind == INEQUALITY))
    y = np.where(eq, mu + rho * rows.c, np.where(on_rows, rho * rows.c - mu, 0.0))
    g = (y[:, None, :] @ rows.J.reshape(n_groups, m, span * nx))[:, 0]
    for a in range(span):
        G[a : a + n_groups] += g[:, a * nx : (a + 1) * nx]
    on = np.flatnonzero(on_rows.any(axis=1))
    if not on.size:
        return
    k = int(on_rows[on].sum(axis=1).max())
    pick = np.argsort(~on_rows[on], axis=1, kind="stable")[:, :k]  # rows in the model first
    keep = np.take_along_axis(on_rows[on], pick, axis=1)
    Ja = np.take_along_axis(rows.J[on].reshape(len(on), m, span * nx), pick[:, :, None], axis=1)
    Ja *= np.sqrt(rho) * keep[:, :, None]
    Jt = Ja.transpose(0, 2, 1)
    views = (band.diag_blocks, band.next_blocks, getattr(band, "second_blocks", None))
    for a in range(span):
        for b in range(a, span):
            # [r, j, i] = entry (frame r + a, row i; frame r + b, column j)
            blk = Jt[:, b * nx : (b + 1) * nx] @ Ja[:, :, a * nx : (a + 1) * nx]
            if b == a:
                blk *= _lower_mask(nx)
            views[b - a][on + a] += blk  # distinct frames: no repeated index


def _predicted_family(rows: Rows, dx: np.ndarray) -> np.ndarray:
    """An extra family's row values after the step, linearised."""
    n_groups, _, span, _ = rows.J.shape
    if not n_groups:
        return rows.c
    return (
        rows.c + sum(rows.J[:, :, a] @ dx[a : a + n_groups, :, None] for a in range(span))[..., 0]
    )


def _predicted(tm: _Terms, ev: _Eval, dx: np.ndarray) -> tuple[np.ndarray, ...]:
    """Inequality values after the step, linearised."""
    dd = dx[1:, 6:] - dx[:-1, 6:]
    cg = tm.c[0] + (ev.Jg @ dx[:, :, None])[:, :, 0]
    return (cg, tm.c[1] - dd, tm.c[2] + dd, tm.c[3] + dx, tm.c[4] - dx)


def _satisfied(v: dict[str, float], o: Options, families: tuple[BandedFamily, ...] = ()) -> bool:
    return (v["ground_m"] <= o.tol_ground_m and v["stance_m"] <= o.tol_stance_m
            and v["velocity_ratio"] <= o.tol_velocity_ratio and v["bounds_rad"] <= o.tol_bounds_rad
            and v["self_m"] <= o.tol_self_m and all(v[f.key] <= f.tol for f in families))  # fmt: skip


def _step(
    G0: np.ndarray,
    base: _Band,
    work: _Band,
    scale: np.ndarray,
    lam: np.ndarray,
    tm: _Terms,
    ev: _Eval,
    mu: Multipliers,
    pr: Window,
    o: Options,
    act: tuple[np.ndarray, ...],
    rounds: int,
    lin: Linearisation,
    families: tuple[BandedFamily, ...] = (),
) -> tuple[np.ndarray | None, tuple[np.ndarray, ...], int]:
    """Damped Gauss-Newton step of the piecewise-quadratic model: the inequalities that
    the step itself would activate are added and the step recomputed (semismooth Newton
    on the model, at most ``rounds`` factorisations). ``base`` holds the matrix without
    the inequalities; ``work`` is overwritten."""
    w, nx = G0.shape
    n_fact, dx = 0, None
    mu_self = mu.self_collision[lin.frame, lin.pair]
    a_self = tm.pi_self > 0
    for r in range(rounds):
        work.buf[:] = base.buf
        G = _with_inequalities(G0, work, act, tm, ev, mu, pr, o, (lin, a_self), families)
        work.diag += lam[:, None] * (scale + 1e-6)
        n_fact += 1
        sol = work.factor_solve(G)
        if sol is None:
            return None, act, n_fact
        dx = -sol.reshape(w, nx)
        if r == rounds - 1:
            break
        # Constraints the step would violate by more than the tolerances join the model.
        tol_v = o.tol_velocity_ratio * pr.vmax
        tols = (o.tol_ground_m, tol_v, tol_v, o.tol_bounds_rad, o.tol_bounds_rad)
        new = [(m - rho * (c + tol)) > 0 for m, c, rho, tol in
               zip(mu[:5], _predicted(tm, ev, dx), _rhos(o), tols)]  # fmt: skip
        for fam, rows, m in zip(families, ev.fam, mu.family):
            rho, c = fam.rho * o.rho_family, _predicted_family(rows, dx)
            new.append((rows.kind == INEQUALITY) & ((m - rho * (c + fam.tol)) > 0))
        nxt = tuple(a | n for a, n in zip(act, new))  # grow only: the rounds terminate
        c_next = tm.c_self + lin.predicted(dx)
        s_next = a_self | ((mu_self - o.rho_self * (c_next + o.tol_self_m)) > 0)
        if all(np.array_equal(a, b) for a, b in zip(act, nxt)) and np.array_equal(a_self, s_next):
            break
        act, a_self = nxt, s_next
    return dx, act, n_fact


def solve_window(
    fm: FrameModel,
    X0: np.ndarray,
    pr: Window,
    options: Options | None = None,
    mu: Multipliers | None = None,
    families: tuple[BandedFamily, ...] = (),
) -> tuple[np.ndarray, Multipliers, Info]:
    """Solve one window from X0 (W, nx); the first ``pr.n_fixed`` frames stay as in X0;
    ``families``: extra constraint families (``families.py``)."""
    target = options or Options()
    tic = time.perf_counter()
    # Penalty continuation: start soft (the linearised ground heights are poor for large
    # first steps), stiffen x10 at every multiplier update up to the target penalties.
    # Multipliers carried from the previous window already hold most of the constraint
    # forces, so such a window starts stiffer.
    s0 = target.rho_start if mu is None else target.rho_start_carried
    o = target._replace(
        rho_ground=target.rho_ground * s0,
        rho_stance=target.rho_stance * s0,
        rho_velocity=target.rho_velocity * s0,
        rho_bounds=target.rho_bounds * s0,
        rho_self=target.rho_self * s0,
        rho_family=target.rho_family * s0,
    )
    w, nx = X0.shape
    X = X0.copy()
    sc = pr.self_collision
    mu = mu or Multipliers.zeros(w, nx, fm.n_ground, sc.n_pairs if sc is not None else 0,
                                 families)  # fmt: skip

    def linearise(X: np.ndarray, mu: Multipliers) -> Linearisation:
        """The self-collision rows at X (exact MuJoCo distances there)."""
        if sc is None:
            return Linearisation.empty(X)
        return sc.linearise(X, pr.P, mu.self_collision)

    def moved(lin: Linearisation, X: np.ndarray, mu: Multipliers) -> Linearisation:
        """The rows at a trial point X: the merit sees the distances there, not a model."""
        return lin if sc is None else sc.update(lin, X, pr.P, mu.self_collision)

    def verified(lin: Linearisation, X: np.ndarray, mu: Multipliers) -> Linearisation:
        """The rows at X where every pair is exact or bounded (``SelfCollisionModel.verify``)."""
        return lin if sc is None else sc.verify(lin, X, pr.P, mu.self_collision)

    lin = linearise(X, mu)
    ev = _evaluate(fm, X, pr, families)
    tm = _terms(X, ev, pr, mu, o, lin, families)
    lam = np.full(w, o.damping)  # LM damping per frame: raised only where the model failed
    u = _half_width(nx, families)
    base, work = _Band(w, nx, u), _Band(w, nx, u)
    n_fact, converged, it = 0, False, 0
    rounds = max(o.active_rounds, o.active_rounds_family) if families else o.active_rounds
    for it in range(1, o.max_iter + 1):  # noqa: B007 (reported after the loop)
        G0, scale = _base_system(ev, tm, pr, o, base)
        act0 = tuple(p > 0 for p in tm.pi) + tuple(
            (r.kind == INEQUALITY) & (e > 0) for r, e in zip(ev.fam, tm.fmu)
        )
        accepted = False
        for _ in range(4):
            dx, _, nf = _step(G0, base, work, scale, lam, tm, ev, mu, pr, o, act0,
                              rounds, lin, families)  # fmt: skip
            n_fact += nf
            if dx is None:
                lam *= 10.0
                continue
            # Full step; where it raised the frame's merit, shorten it there only (the
            # model is poor in a few frames: a global line search would stall the rest);
            # then backtrack along the whole step; fall back to more damping.
            Xn = X + dx
            evn = _evaluate(fm, Xn, pr, families)
            linn = moved(lin, Xn, mu)
            tmn = _terms(Xn, evn, pr, mu, o, linn, families)
            alpha = 1.0
            if tmn.phi <= tm.phi:
                accepted = True
                lam = np.maximum(lam / 4.0, o.damping_min)
                break
            bad = _dilate(tmn.local > tm.local + 1e-9 * abs(tm.phi), 2)
            lam = np.where(bad, lam * 8.0, lam)
            for alpha in (0.25, 0.4, 0.1):
                a = np.where(bad, alpha, 1.0)[:, None] if alpha == 0.25 else alpha
                Xn = X + a * dx
                evn = _evaluate(fm, Xn, pr, families)
                linn = moved(lin, Xn, mu)
                tmn = _terms(Xn, evn, pr, mu, o, linn, families)
                if tmn.phi <= tm.phi:
                    accepted = True
                    break
            if accepted:
                if alpha < 0.25:
                    lam *= 4.0
                lam = np.minimum(lam, 1e6)
                break
            lam *= 16.0
        if not accepted:
            break
        dphi = tm.phi - tmn.phi
        X, ev, tm, lin = Xn, evn, tmn, linn
        # Inner problem (fixed multipliers) solved: stop, or update the multipliers.
        # Inexact inner solves while the penalties are soft (AL practice): the soft
        # problem's optimum is not the answer, its constraint estimate is.
        soft = np.sqrt(target.rho_ground / o.rho_ground)
        if dphi <= o.ftol * soft * max(abs(tm.phi), 1e-9) or np.abs(dx).max() < o.step_tol:
            if _satisfied(tm.violation, o, families):
                if sc is None:
                    converged = True
                    break
                # Judged on exact distances; if they do not hold, the inner solve goes on
                # with the fresh rows (its multipliers never saw them: no update).
                lin = verified(lin, X, mu)
                tm = _terms(X, ev, pr, mu, o, lin, families)
                if _satisfied(tm.violation, o, families):
                    converged = True
                    break
                continue
            mu_self = np.zeros_like(mu.self_collision)
            mu_self[lin.frame, lin.pair] = tm.pi_self
            mu = Multipliers(*tm.pi, tm.pi_e, mu_self, tm.fmu)
            o = o._replace(**{k: min(getattr(o, k) * 10.0, getattr(target, k)) for k in
                              ("rho_ground", "rho_stance", "rho_velocity", "rho_bounds",
                               "rho_self", "rho_family")})  # fmt: skip
            tm = _terms(X, ev, pr, mu, o, lin, families)
    info = Info(it, n_fact, converged, time.perf_counter() - tic, tm.violation, not accepted)
    return X, mu, info


def _dilate(mask: np.ndarray, k: int) -> np.ndarray:
    """Frames within ``k`` of a True frame."""
    if not mask.any():
        return mask
    c = np.convolve(mask.astype(float), np.ones(2 * k + 1), mode="same")
    return c > 0.5


def _shift(
    mu: Multipliers,
    offset: int,
    w: int,
    nx: int,
    n_ground: int,
    n_pairs: int,
    families: tuple[BandedFamily, ...] = (),
) -> Multipliers:
    """Multipliers of the frames a new window shares with the last one, zeros elsewhere."""
    new = Multipliers.zeros(w, nx, n_ground, n_pairs, families)

    def shifted(old: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        k = min(len(old) - offset, len(fresh))
        if k > 0:
            fresh[:k] = old[offset : offset + k]
        return fresh

    out = [shifted(old, fresh) for old, fresh in zip(mu[:-1], new[:-1])]
    return Multipliers(*out, tuple(shifted(a, b) for a, b in zip(mu.family, new.family)))


def _families_hold(families: tuple[BandedFamily, ...], X: np.ndarray, win: Window) -> bool:
    """Every row of every family within its tolerance at X (held frames excepted)."""
    for f in families:
        rows = _masked(f.rows(X, win), f.span, win)
        viol = _family_terms(rows, np.zeros_like(rows.c), 1.0)[2]
        if viol.max(initial=0.0) > f.tol:
            return False
    return True


class Banded:
    """The banded backend: multipliers of the overlapping frames carry to the next window."""

    name = "banded"

    def __init__(
        self,
        fm: FrameModel,
        options: Options | None = None,
        families: tuple[BandedFamily, ...] = (),
    ) -> None:
        self.fm, self.options, self.families = fm, options or Options(), tuple(families)

    def solve(
        self, win: Window, X0: np.ndarray, carry: Multipliers | None, effort: int = 1
    ) -> tuple[np.ndarray, Multipliers, WindowInfo]:
        """``effort`` multiplies the iteration limit (retries)."""
        o = self.options._replace(max_iter=self.options.max_iter * effort)
        n_kinematic, s_kinematic = 0, 0.0
        if self.families and o.kinematic_start:
            kin = carry._replace(family=()) if carry is not None else None
            X0, mu0, first = solve_window(self.fm, X0, win, o, kin)
            n_kinematic, s_kinematic = first.iterations, first.seconds
            if first.converged and _families_hold(self.families, X0, win):
                # Every family row holds at the kinematic optimum: with zero multipliers
                # for them it is the full NLP's solution too.
                fam = Multipliers.zeros(len(X0), self.fm.nx, 0, 0, self.families).family
                return X0, mu0._replace(family=fam), WindowInfo(CONVERGED, n_kinematic,
                                                                s_kinematic, CONVERGED)  # fmt: skip
        X, mu, info = solve_window(self.fm, X0, win, o, carry, self.families)
        status = CONVERGED if info.converged else STALLED if info.stalled else MAX_ITER
        return X, mu, WindowInfo(status, n_kinematic + info.iterations, s_kinematic + info.seconds,
                                 status)  # fmt: skip

    def carry_over(self, mu: Multipliers, offset: int, w: int) -> Multipliers:
        """The multipliers of a window starting ``offset`` frames later, ``w`` frames long."""
        return _shift(mu, offset, w, self.fm.nx, self.fm.n_ground, mu.self_collision.shape[1],
                      self.families)  # fmt: skip
