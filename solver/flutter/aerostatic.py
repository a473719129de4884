"""The aerostatic state ``W_s(dT, lambda)`` continued in ``lambda`` (formulation sec. 6).

Contract: :class:`_StaticTracker` returns the converged static state at any ``lambda``
(nearest converged state reused, Newton from a secant predictor, halved steps, with a
flat-state fallback for flat panels only where the flat state is stable);
:func:`initial_static_state` gives the state at ``(dT, lambda = 0)`` by continuation in
``dT``. ``W`` vectors have shape ``(n,)`` (all DOFs).

Why a module: the statics along the flow parameter are the part of the flutter analysis
that can fail (folds, snap-through); the grid driver, the interval scan and the sweep all
share this one tracker.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..model import PanelModel, aero_matrix_full, banded_solver, internal_force
from ..static import DEFAULT_RTOL, DEFAULT_TOL, static_path
from .aeroelastic import Linearisation


# ----------------------------------------------------------------------------- static
def _scaled_residual(model: PanelModel, Psi: np.ndarray) -> float:
    ref = model.D110 * model.h**2 / model.a**2
    return float(np.max(np.abs(Psi * model.dof_scale)) / ref)


def _wmax_over_h(model: PanelModel, W: np.ndarray) -> float:
    w = model.nodal_deflection(W).ravel()
    return float(w[np.argmax(np.abs(w))] / model.h)


class _StaticTracker:
    """Aerostatic state ``W_s(dT, lambda)`` continued in ``lambda`` (with a flat fallback).

    ``state(lam)`` starts from the nearest converged state: reuses it when it still
    balances the load at ``lam`` (scaled residual below ``DEFAULT_RTOL``), else runs
    Newton from a secant predictor, else marches with halved steps down to
    ``min_step``. A converged Newton solution is accepted only when it stays on the
    branch: its deflection differs from the predictor by at most
    ``jump_tol h + 0.5 |predicted increment|`` (nodal ``w``), otherwise the step is
    halved (Newton from a far predictor can land on another equilibrium, e.g. the flat
    state past a fold). For a flat panel whose branch ended, the flat state is taken
    when ``stable(W, lam)`` says it is stable there. ``last_ok``/``first_fail`` bracket
    the end of the branch.
    """

    def __init__(self, model: PanelModel, dT: float, W0: np.ndarray, log: list, *,
                 lam0: float = 0.0, stable=None, min_step: float = 0.05,
                 max_step: float = 10.0, max_iter: int = 8, jump_tol: float = 0.05):
        self.model, self.dT, self.log = model, float(dT), log
        self.points: list[tuple[float, np.ndarray, str]] = [(float(lam0), W0, "initial")]
        self.stable = stable
        self.min_step, self.max_step, self.max_iter = min_step, max_step, max_iter
        self.jump_tol = jump_tol
        self.last_ok = float(lam0)
        self.first_fail = np.inf
        self.solves = 0
        self.jumps = 0
        self._lins: dict = {}
        self._flat = None
        self._loads: tuple | None = None  # (W, f(W), A_a W_b + P_sal, copy of W)

    # -- helpers
    def _nearest(self, lam, branch=None):
        pts = [p for p in self.points if branch is None or p[2] == branch] or self.points
        return min(pts, key=lambda p: abs(p[0] - lam))

    def _add(self, lam, W, branch):
        self.points.append((float(lam), W, branch))
        if lam > self.last_ok and branch != "flat":
            self.last_ok = float(lam)

    def _predict(self, lam, lam1, W1, branch):
        others = [p for p in self.points if p[2] == branch and p[0] != lam1]
        if not others:
            return W1
        lam2, W2, _ = min(others, key=lambda p: abs(p[0] - lam1))
        if abs(lam - lam1) > 2.0 * abs(lam1 - lam2):
            return W1
        return W1 + (W1 - W2) * (lam - lam1) / (lam1 - lam2)

    def _continued(self, lam, lam_from, W_from, branch):
        """Newton from the secant predictor, accepted only if it stays on the branch."""
        pred = self._predict(lam, lam_from, W_from, branch)
        W = self._newton(lam, pred)
        if W is None:
            return None
        m = self.model
        w_pred = m.nodal_deflection(pred)
        inc = np.max(np.abs(w_pred - m.nodal_deflection(W_from))) / m.h
        err = np.max(np.abs(m.nodal_deflection(W) - w_pred)) / m.h
        if err > self.jump_tol + 0.5 * inc:
            self.jumps += 1
            return None
        return W

    def _newton(self, lam, guess):
        """Newton-Raphson with :func:`solver.static.solve_static`'s convergence test.

        Returns the converged ``W`` (or None) and keeps the last tangent ``K_tan`` (at
        the iterate one step of ``<= DEFAULT_TOL`` before ``W``) for the linearisation.
        """
        m, dT = self.model, self.dT
        self.solves += 1
        bs = banded_solver(m)
        nb = m.n_b
        A = aero_matrix_full(m)
        W = np.array(guess, dtype=float)
        prev_step = np.inf
        for it in range(self.max_iter):
            f, K = internal_force(m, W, dT)
            Psi = f.copy()
            Psi[:nb] += lam * (m.A_a @ W[:nb] + m.P_sal)
            if not np.isfinite(_scaled_residual(m, Psi)):
                return None
            J = sp.csr_matrix((K.data + lam * A.data, K.indices, K.indptr), shape=K.shape)
            try:
                dW = bs.solve(J, -Psi)
            except (RuntimeError, ValueError, sla.LinAlgError):
                return None
            if not np.all(np.isfinite(dW)):
                return None
            W = W + dW
            step = float(np.max(np.abs(dW) / m.dof_scale))
            if step <= DEFAULT_TOL:
                Psi = self._residual(W, lam)  # f(W) kept: W is reused at the next lambda
                if _scaled_residual(m, Psi) <= DEFAULT_RTOL:
                    W.setflags(write=False)
                    self._lins[id(W)] = Linearisation(m, W, dT, K)
                    return W
            if step > 1e6 or (it >= 2 and step > prev_step):
                return None  # diverging (Newton converges quadratically or not at all here)
            prev_step = step
        return None

    def _residual(self, W, lam):
        """``residual(model, W, dT, lam, tangent=False)[0]``, the same operations, with
        ``f(W)`` and ``A_a W_b + P_sal`` kept for the last ``W`` (a state reused at another
        ``lambda``: the flat state at every step of a flat panel at ``dT = 0``)."""
        m = self.model
        c = self._loads
        if c is None or c[0] is not W or (W.flags.writeable and not np.array_equal(W, c[3])):
            lin = self._lins.get(id(W))
            if lin is not None and lin.W is W and lin.f is not None and not W.flags.writeable:
                f = lin.f  # assembled with the tangent of the linearisation at W
            else:
                f, _ = internal_force(m, W, self.dT, tangent=False)
            c = self._loads = (W, f, m.A_a @ W[:m.n_b] + m.P_sal, W.copy())
        _, f, load, _ = c
        if lam != 0.0:
            f = f.copy()
            f[:m.n_b] += lam * load
        return f

    def linearisation(self, W) -> Linearisation:
        lin = self._lins.get(id(W))
        if lin is None or lin.W is not W:
            lin = self._lins[id(W)] = Linearisation(self.model, W, self.dT)
        return lin

    def flat_state(self):
        """The flat (membrane-only) state if it is an equilibrium, else None."""
        if self._flat is None:
            from ..buckling import prebuckling_state

            W = prebuckling_state(self.model, self.dT)
            f, _ = internal_force(self.model, W, self.dT, tangent=False)
            ok = _scaled_residual(self.model, f) <= DEFAULT_RTOL
            self._flat = (W if ok else None,)
        return self._flat[0]

    # -- main entry
    def state(self, lam: float, branch: str | None = None):
        """Converged ``W`` at ``lam`` (None when no stable static state was found)."""
        m = self.model
        lam = float(lam)
        lam0, W0, br = self._nearest(lam, branch)
        if lam0 == lam:
            return W0
        if _scaled_residual(m, self._residual(W0, lam)) <= DEFAULT_RTOL:
            self._add(lam, W0, br)
            return W0
        W = self._continued(lam, lam0, W0, br)
        if W is None:
            W = self._march(lam0, W0, lam, br)
        if W is not None:
            self._add(lam, W, br)
            return W
        if lam > lam0:
            self.first_fail = min(self.first_fail, lam)
        if m.is_flat and br != "flat":
            flat = self.flat_state()
            if flat is not None and self.stable is not None:
                ok, why = self.stable(flat, lam)
                if ok:
                    self.log.append(f"lambda={lam:.6g}: the aerostatic branch ended or rejoined "
                                    f"the flat state (last state at lambda={self.last_ok:.6g}); "
                                    f"took the flat state, a "
                                    f"stable equilibrium of the flat panel there ({why})")
                    self._add(lam, flat, "flat")
                    return flat
                self.log.append(f"lambda={lam:.6g}: the aerostatic branch ended (last state at "
                                f"lambda={self.last_ok:.6g}); the flat state is an equilibrium "
                                f"there but not stable ({why}): not taken")
        return None

    def _march(self, lam0, W0, lam, branch):
        """March from ``(lam0, W0)`` to ``lam``: steps of ``<= max_step``; after a failure
        at ``lam_f`` the step is halved (one Newton solve from the last state); after a
        success the failed ``lam_f`` is tried again from the new state, with at most the
        step that succeeded. Gives up when the step falls below ``min_step``."""
        direction = 1.0 if lam > lam0 else -1.0
        step = min(abs(lam - lam0), self.max_step)
        p, W = lam0, W0
        while p != lam:
            nxt = lam if abs(lam - p) <= step * (1 + 1e-12) else p + direction * step
            if abs(nxt - p) < self.min_step:
                return None
            Wn = self._continued(nxt, p, W, branch)
            if Wn is None:
                step = 0.5 * abs(nxt - p)
                if direction > 0:
                    self.first_fail = min(self.first_fail, nxt)
                continue
            if nxt != lam:
                self._add(nxt, Wn, branch)
            step = abs(nxt - p)
            p, W = nxt, Wn
        return W


def initial_static_state(model: PanelModel, dT: float, log: list):
    """Static state at ``(dT, lambda = 0)`` by continuation in ``dT`` (seeded for flat panels).

    Returns
    -------
    W : ndarray or None
    postbuckled : bool
    """
    n = int(np.ceil(abs(dT) / 5.0))
    # steps of <= 5 C from the unloaded state (at dT = 0 that state alone: a second solve
    # at the same dT would start from the converged state and return it)
    path = static_path(model, np.linspace(0.0, dT, n + 1), "dT")
    log.extend(path.log)
    st = path.states[-1]
    if not st.converged:
        return None, False
    return st.W, _is_postbuckled(model, st.W)


def _is_postbuckled(model, W) -> bool:
    return bool(model.is_flat and np.max(np.abs(model.nodal_deflection(W))) > 1e-3 * model.h)


