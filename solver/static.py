"""Static aerothermal state ``W_s(T, lambda)`` (formulation sec. 5, paper Eqs. 14-18).

Solver contract (after scipy's ``solve_ivp``): every function returns a frozen
result object carrying ``converged``, ``iterations``, ``residual`` and a
``status``/``message``; a state that did not converge has ``W`` filled with NaN
(its last iterate is kept in ``last_iterate`` for diagnosis), so a failed solve
can never be mistaken for a number.

* :func:`solve_static`: Newton-Raphson on
  ``Psi(W) = f(W) + lambda (A_a W_b + P_sal) - p F_p = 0`` with the Jacobian
  ``K_tan + lambda A_a``; converged when ``max|dW_i| / s_i <= tol`` (the paper's
  criterion, with each DOF scaled by its typical size ``s_i``) and the scaled
  residual ``max|Psi_i s_i| / (D110 h^2 / a^2) <= rtol``.
* :func:`static_path`: continuation in ``dT`` (or ``lambda``) from the previous
  converged state, with step bisection, and a seed onto the postbuckled branch of
  a flat panel when the trivial state loses stability.
* :func:`arc_length_path`: pseudo-arc-length continuation (Keller) in
  ``(W, p)`` for ``p`` one of ``dT``, ``lam``, ``pressure``; it follows the path
  through limit points where plain Newton in ``p`` fails (snap-through).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .model import PanelModel, banded_solver, internal_force, residual

DEFAULT_TOL = 1e-8
DEFAULT_RTOL = 1e-7


@dataclass(frozen=True)
class StaticState:
    """One static equilibrium ``W_s`` (or a failed attempt at one).

    Attributes
    ----------
    W : ndarray, shape (n,)
        Free DOF vector; all NaN when ``converged`` is False.
    dT, lam, pressure : float
        Temperature rise (deg C), nondimensional dynamic pressure, uniform
        pressure (Pa, +z).
    converged : bool
    iterations : int
        Newton iterations used.
    residual : float
        Final scaled residual ``max|Psi_i s_i| / (D110 h^2/a^2)``.
    step : float
        Final scaled Newton step ``max|dW_i / s_i|``.
    status : str
        ``"converged"``, ``"max_iterations"``, ``"nonfinite"`` or ``"singular"``.
    last_iterate : ndarray, shape (n,)
        The last Newton iterate (for diagnosis only).
    """

    W: np.ndarray
    dT: float
    lam: float
    pressure: float
    converged: bool
    iterations: int
    residual: float
    step: float
    status: str
    last_iterate: np.ndarray = field(repr=False)
    h: float = field(repr=False, default=1.0)
    _w_nodes: np.ndarray | None = field(repr=False, default=None)

    @property
    def wmax_over_h(self) -> float:
        """Signed largest ``|w| / h`` over the nodes (NaN when not converged)."""
        if not self.converged or self._w_nodes is None:
            return float("nan")
        w = self._w_nodes.ravel()
        return float(w[np.argmax(np.abs(w))] / self.h)

    @property
    def w_center_over_h(self) -> float:
        """``w / h`` at the panel centre (NaN when not converged)."""
        if not self.converged or self._w_nodes is None:
            return float("nan")
        return float(self._center / self.h)

    _center: float = field(repr=False, default=float("nan"))


def _scaled_residual(model: PanelModel, Psi: np.ndarray) -> float:
    ref = model.D110 * model.h**2 / model.a**2
    return float(np.max(np.abs(Psi * model.dof_scale)) / ref)


def _solve(model, J, rhs, symmetric=False):
    """Solve ``J x = rhs`` for J on the tangent's pattern; None when J is singular.

    A symmetric ``J`` (``lambda = 0``) is tried with a banded Cholesky first (about
    six times cheaper than the banded LU, and it succeeds whenever the state is
    stable); an indefinite or unsymmetric one goes to the banded LU.
    """
    solver = banded_solver(model)
    try:
        x = None
        if symmetric:
            x = solver.solve_spd(J, rhs)
        if x is None:
            x = solver.solve(J, rhs)
    except (RuntimeError, ValueError, sla.LinAlgError):
        return None
    if not np.all(np.isfinite(x)):
        return None
    return x


def make_state(model: PanelModel, W, dT, lam, pressure, converged, it, res, step, status):
    """Build a :class:`StaticState`, blanking ``W`` when not converged."""
    W = np.asarray(W, dtype=float)
    if converged:
        w_nodes = model.nodal_deflection(W)
        center = float(model.deflection_at(W, model.a / 2, model.b / 2)[0])
        Wout = W.copy()
    else:
        w_nodes, center = None, float("nan")
        Wout = np.full_like(W, np.nan)
    Wout.setflags(write=False)
    return StaticState(Wout, float(dT), float(lam), float(pressure), bool(converged), int(it),
                       float(res), float(step), status, W.copy(), model.h, w_nodes, center)


def solve_static(model: PanelModel, dT: float, lam: float = 0.0, pressure: float = 0.0,
                 W0: np.ndarray | None = None, *, tol: float = DEFAULT_TOL,
                 rtol: float = DEFAULT_RTOL, max_iter: int = 30) -> StaticState:
    """Newton-Raphson for the static aerothermal state at one ``(dT, lambda, p)``.

    Parameters
    ----------
    model : PanelModel
    dT : float
        Temperature rise above ``T_ref`` (deg C).
    lam : float
        Nondimensional dynamic pressure.
    pressure : float
        Uniform static pressure (Pa, acting in +z).
    W0 : ndarray, shape (n,), optional
        Initial guess (default zero: the undeformed initial shape).
    tol, rtol : float
        Step and residual tolerances (see module docstring).
    max_iter : int

    Returns
    -------
    StaticState
    """
    W = model.zeros() if W0 is None else np.array(W0, dtype=float)
    if W.shape != (model.n,):
        raise ValueError(f"W0 must have shape ({model.n},) (got {W.shape})")
    step = np.inf
    res = np.inf
    for it in range(1, max_iter + 1):
        Psi, J = residual(model, W, dT, lam, pressure)
        res = _scaled_residual(model, Psi)
        if not np.isfinite(res):
            return make_state(model, W, dT, lam, pressure, False, it, res, step, "nonfinite")
        dW = _solve(model, J, -Psi, symmetric=(lam == 0.0))
        if dW is None:
            return make_state(model, W, dT, lam, pressure, False, it, res, step, "singular")
        W = W + dW
        step = float(np.max(np.abs(dW) / model.dof_scale))
        if step <= tol:
            Psi, _ = residual(model, W, dT, lam, pressure, tangent=False)
            res = _scaled_residual(model, Psi)
            if res <= rtol:
                return make_state(model, W, dT, lam, pressure, True, it, res, step, "converged")
        if step > 1e6:
            return make_state(model, W, dT, lam, pressure, False, it, res, step, "nonfinite")
    return make_state(model, W, dT, lam, pressure, False, max_iter, res, step, "max_iterations")


# ----------------------------------------------------------------------------- stability
def condensed_tangent(model: PanelModel, K) -> np.ndarray:
    """Membrane-condensed tangent ``Kbar = K_bb - K_bm K_mm^-1 K_mb`` (dense, n_b x n_b).

    Parameters
    ----------
    model : PanelModel
    K : scipy.sparse matrix or ndarray, shape (n, n)
        Tangent (optionally with ``lambda A_a``) at a state.
    """
    nb = model.n_b
    K = K.toarray() if sp.issparse(K) else np.asarray(K)
    Kbb, Kbm, Kmb, Kmm = K[:nb, :nb], K[:nb, nb:], K[nb:, :nb], K[nb:, nb:]
    if model.n_m == 0:
        return Kbb.copy()
    return Kbb - Kbm @ sla.solve(Kmm, Kmb, assume_a="sym", check_finite=False)


def lowest_stiffness_mode(model: PanelModel, W: np.ndarray, dT: float):
    """Lowest eigenpair of ``Kbar(W) phi = k M_b phi`` (symmetric, lambda = 0).

    Returns
    -------
    k : float
        Lowest eigenvalue (1/s^2): negative means the state is unstable.
    phi : ndarray, shape (n,)
        Full free vector of the mode (membrane part condensed), ``max|w| = 1``.
    """
    _, K = internal_force(model, W, dT)
    Kbar = condensed_tangent(model, K)
    Kbar = 0.5 * (Kbar + Kbar.T)
    k, v = sla.eigh(Kbar, model.M_b.toarray(), subset_by_index=[0, 0], check_finite=False)
    phi_b = v[:, 0]
    Kd = K.toarray()
    nb = model.n_b
    phi_m = -sla.solve(Kd[nb:, nb:], Kd[nb:, :nb] @ phi_b, assume_a="sym")
    phi = np.concatenate([phi_b, phi_m])
    w = model.nodal_deflection(phi).ravel()
    phi /= w[np.argmax(np.abs(w))]
    return float(k[0]), phi


# ----------------------------------------------------------------------------- paths
@dataclass(frozen=True)
class StaticPath:
    """A sequence of static states along a continuation parameter.

    Attributes
    ----------
    parameter : str
        ``"dT"``, ``"lam"`` or ``"pressure"``.
    values : ndarray, shape (m,)
        Requested parameter values.
    states : tuple of StaticState
        One per value (``converged`` False where the solver failed there).
    log : tuple of str
        What the continuation did (step bisections, seeds, failures).
    """

    parameter: str
    values: np.ndarray
    states: tuple
    log: tuple

    @property
    def converged(self) -> np.ndarray:
        return np.array([s.converged for s in self.states])

    @property
    def wmax_over_h(self) -> np.ndarray:
        return np.array([s.wmax_over_h for s in self.states])

    @property
    def w_center_over_h(self) -> np.ndarray:
        return np.array([s.w_center_over_h for s in self.states])


def _seed_postbuckled(model, state, log, amplitude, sign):
    """If ``state`` is a trivial, unstable state of a flat panel, jump to the buckled branch."""
    if not (model.is_flat and state.converged):
        return state
    w = model.nodal_deflection(state.W)
    if np.max(np.abs(w)) > 1e-6 * model.h:
        return state
    _, K = internal_force(model, state.W, state.dT)
    if banded_solver(model).is_positive_definite(K):
        return state
    k, phi = lowest_stiffness_mode(model, state.W, state.dT)
    if k >= 0:
        return state
    trial = solve_static(model, state.dT, state.lam, state.pressure,
                         state.W + sign * amplitude * model.h * phi)
    if trial.converged and np.max(np.abs(model.nodal_deflection(trial.W))) > 1e-3 * model.h:
        log.append(f"dT={state.dT:g}: trivial state unstable (k_min={k:.3g}); seeded the "
                   f"postbuckled branch with {sign * amplitude:+g} h of the buckling mode")
        return trial
    log.append(f"dT={state.dT:g}: trivial state unstable but the buckled-branch seed "
               "did not converge")
    return state


def static_path(model: PanelModel, values, parameter: str = "dT", *, dT: float = 0.0,
                lam: float = 0.0, pressure: float = 0.0, seed: bool = True,
                seed_amplitude: float = 0.5, seed_sign: float = 1.0, max_bisections: int = 6,
                W0: np.ndarray | None = None, tol: float = DEFAULT_TOL,
                progress=None) -> StaticPath:
    """Continuation of the static state over a parameter (Newton with bisection).

    Parameters
    ----------
    model : PanelModel
    values : array_like, shape (m,)
        Parameter values, in path order.
    parameter : {"dT", "lam", "pressure"}
        Which of ``dT``, ``lam``, ``pressure`` is varied; the others are fixed.
    dT, lam, pressure : float
        The fixed values of the other parameters.
    seed : bool
        Seed the postbuckled branch of a flat panel when the trivial state is unstable.
    seed_amplitude, seed_sign : float
        Amplitude (in ``h``) and sign of the buckling-mode seed.
    max_bisections : int
        How often a failed increment is halved before the point is reported failed.
    W0 : ndarray, optional
        Starting guess for the first value.
    progress : callable, optional
        Called with the number of values done (for progress bars).

    Returns
    -------
    StaticPath
    """
    if parameter not in ("dT", "lam", "pressure"):
        raise ValueError(f"parameter must be 'dT', 'lam' or 'pressure' (got {parameter!r})")
    values = np.asarray(values, dtype=float).ravel()
    fixed = {"dT": dT, "lam": lam, "pressure": pressure}

    def solve_at(p, guess):
        args = dict(fixed)
        args[parameter] = p
        return solve_static(model, args["dT"], args["lam"], args["pressure"], guess, tol=tol)

    def seed_fn(st, log):
        return _seed_postbuckled(model, st, log, seed_amplitude, seed_sign)

    def jump_fn(history, p, W, log):
        _flag_jump(model, history, p, W, parameter, log)

    states, log = continuation(
        solve_at, values, model.zeros() if W0 is None else np.asarray(W0, float),
        vector=lambda st: st.W, parameter=parameter, max_bisections=max_bisections,
        seed=seed_fn if (seed and parameter == "dT") else None, after=jump_fn,
        progress=progress)
    return StaticPath(parameter, values, states, log)


def continuation(solve_at, values, x0, *, vector, parameter: str, max_bisections: int = 6,
                 seed=None, after=None, progress=None):
    """Newton continuation of a static state over parameter values (FE model or ROM).

    Each value starts from the secant extrapolation of the last two converged states (the
    last state before that, ``x0`` at first); a value that fails is reached again from
    the last converged one with its increment halved up to ``max_bisections`` times.

    Parameters
    ----------
    solve_at : callable
        ``solve_at(p, guess) -> state``, a state with ``converged`` and ``status``.
    values : ndarray, shape (m,)
        Parameter values, in path order.
    x0 : ndarray
        Starting guess for the first value.
    vector : callable
        ``vector(state) -> ndarray``, the state's unknowns (``W`` or ``q``).
    parameter : str
        Name of the parameter (for the log).
    max_bisections : int
    seed : callable, optional
        ``seed(state, log) -> state`` on every converged state (the postbuckled seed).
    after : callable, optional
        ``after(history, p, x, log)`` on every converged state once two are known, before
        it joins ``history`` (the list of converged ``(p, x)``): the jump detector.
    progress : callable, optional
        Called with the number of values done.

    Returns
    -------
    states : tuple
    log : tuple of str
    """
    log: list[str] = []
    states = []
    x_last = x0
    p_last = None
    history: list[tuple[float, np.ndarray]] = []  # converged (p, x) for the secant predictor
    for k, p in enumerate(values):
        guess = x_last
        if len(history) >= 2 and history[-1][0] != history[-2][0]:
            (pa, xa), (pb, xb) = history[-2], history[-1]
            guess = xb + (xb - xa) * (p - pb) / (pb - pa)
        st = solve_at(p, guess)
        if not st.converged and p_last is not None:
            st, halvings = _march(solve_at, x_last, p_last, p, max_bisections, vector)
            if st.converged:
                log.append(f"{parameter}={p:g}: converged after {halvings} step bisection(s)")
            else:
                log.append(f"{parameter}={p:g}: Newton did not converge (status {st.status}) "
                           f"with up to {max_bisections} bisections of the increment")
        if seed is not None and st.converged:
            st = seed(st, log)
        if after is not None and st.converged and len(history) >= 2:
            after(history, p, vector(st), log)
        states.append(st)
        if st.converged:
            x_last, p_last = vector(st), p
            history.append((p, x_last))
        if progress is not None:
            progress(k + 1)
    return tuple(states), tuple(log)


def _flag_jump(model, history, p, W, parameter, log):
    """Log a suspected jump across a limit point (snap-through) between path points.

    Newton continuation can converge on another branch after a limit point without
    failing; a deflection change much larger than the previous increment's (more than
    four times it, and more than ``0.2 h``) marks it, so that the user can trace the
    path with :func:`arc_length_path` instead.
    """
    (p0, W0), (p1, W1) = history[-2], history[-1]
    w0, w1, w2 = (model.nodal_deflection(x) for x in (W0, W1, W))
    d_prev = np.max(np.abs(w1 - w0)) * abs((p - p1) / (p1 - p0)) if p1 != p0 else 0.0
    d_now = np.max(np.abs(w2 - w1))
    if d_now > 0.2 * model.h and d_now > 4.0 * d_prev:
        log.append(f"{parameter}={p:g}: the deflection jumped by {d_now / model.h:.3g} h from "
                   f"{parameter}={p1:g} (previous increment {d_prev / model.h:.3g} h): probably "
                   "a jump across a limit point (snap-through); trace it with arc_length_path")


def _march(solve_at, x_start, p_start, p_target, max_bisections, vector):
    """March from a converged ``(p_start, x_start)`` to ``p_target`` with halved steps."""
    step = p_target - p_start
    p_cur, x = p_start, x_start
    halvings = 0
    while True:
        last = abs(p_target - p_cur) <= abs(step) * (1 + 1e-12)
        p_next = p_target if last else p_cur + step
        st = solve_at(p_next, x)
        if st.converged:
            if last:
                return st, halvings
            p_cur, x = p_next, vector(st)
        else:
            step /= 2
            halvings += 1
            if halvings > max_bisections:
                return solve_at(p_target, x), halvings


# ----------------------------------------------------------------------------- arc length
@dataclass(frozen=True)
class ArcLengthPath:
    """Result of :func:`arc_length_path`.

    Attributes
    ----------
    parameter : str
    p : ndarray, shape (m,)
        Parameter value of each converged point.
    W : ndarray, shape (m, n)
    wmax_over_h, w_center_over_h : ndarray, shape (m,)
    iterations : ndarray of int, shape (m,)
    limit_points : ndarray of int
        Indices where ``dp/ds`` changed sign (limit points passed).
    converged : bool
        True when all requested steps converged.
    message : str
    """

    parameter: str
    p: np.ndarray
    W: np.ndarray
    wmax_over_h: np.ndarray
    w_center_over_h: np.ndarray
    iterations: np.ndarray
    limit_points: np.ndarray
    converged: bool
    message: str


def _dpsi_dp(model, W, parameter, dT, lam, pressure):
    nb = model.n_b
    g = np.zeros(model.n)
    if parameter == "lam":
        g[:nb] = model.A_a @ W[:nb] + model.P_sal
    elif parameter == "pressure":
        g[:nb] = -model.F_p
    else:
        eps = 1e-3
        fp, _ = internal_force(model, W, dT + eps, tangent=False)
        fm, _ = internal_force(model, W, dT - eps, tangent=False)
        g = (fp - fm) / (2 * eps)
    return g


def arc_length_path(model: PanelModel, parameter: str, start: StaticState, ds: float,
                    n_steps: int, *, direction: float = 1.0, p_scale: float | None = None,
                    tol: float = 1e-9, max_iter: int = 25, p_stop: float | None = None,
                    stop=None, sparse_above: int = 800, ds_max: float | None = None,
                    fast_iter: int = 4, toward=None) -> ArcLengthPath:
    """Pseudo-arc-length continuation from a converged state.

    Unknowns ``(W, p)`` in scaled form ``(W_i / s_i, p / p_scale)``; each step
    predicts along the unit tangent of the path and corrects with Newton on the
    bordered system ``[J, dPsi/dp; t_W', t_p] [dW; dp] = -[Psi; g]`` where ``g``
    is the arc-length constraint (the hyperplane normal to the tangent at
    distance ``ds``).

    Parameters
    ----------
    model : PanelModel
    parameter : {"dT", "lam", "pressure"}
    start : StaticState
        A converged starting point.
    ds : float
        Arc-length step in the scaled space.
    n_steps : int
    direction : float
        +1 to start with increasing ``p``, -1 decreasing.
    p_scale : float, optional
        Scale of the parameter (default: 10 C, 100, or ``D110 h / a^4``).
    p_stop : float, optional
        Stop once ``p`` passes this value.
    stop : callable, optional
        ``stop(p, W) -> str or None`` after each converged step; a string stops the
        path with the message ``"stopped: <string>"`` (``converged`` stays True).
    sparse_above : int
        Above this many DOFs the bordered systems are solved by block elimination
        (Keller's bordering algorithm) with a sparse LU of ``J`` instead of a dense
        solve of the bordered matrix.

    Returns
    -------
    ArcLengthPath
    """
    if not start.converged:
        raise ValueError("arc_length_path: the starting state must be converged")
    if p_scale is None:
        # pressure: of the order that deflects a plate by ~h (w = 0.00126 p a^4 / D, clamped)
        p_scale = {"dT": 10.0, "lam": 100.0,
                   "pressure": 500.0 * model.D110 * model.h / model.a**4}[parameter]
    fixed = {"dT": start.dT, "lam": start.lam, "pressure": start.pressure}
    s = model.dof_scale
    n = model.n

    def psi_jac(W, p):
        args = dict(fixed)
        args[parameter] = p
        Psi, J = residual(model, W, args["dT"], args["lam"], args["pressure"])
        g = _dpsi_dp(model, W, parameter, args["dT"], args["lam"], args["pressure"])
        return Psi, J, g

    sparse = n > sparse_above

    def tangent_at(W, p, prev, Jg=None):
        _, J, g = psi_jac(W, p) if Jg is None else (None, *Jg)
        # scaled: J~ = J diag(s), g~ = g p_scale; solve J~ z = -g~ (dp~ = 1)
        z = None
        if sparse:
            try:
                z = spla.splu(sp.csc_matrix(J @ sp.diags(s))).solve(-g * p_scale)
            except RuntimeError:
                z = None
            if z is not None and not np.all(np.isfinite(z)):
                z = None
        if z is None:
            Jd = J.toarray() * s[None, :]
            try:
                z = sla.solve(Jd, -g * p_scale)
            except sla.LinAlgError:
                z = sla.lstsq(Jd, -g * p_scale)[0]
        t = np.concatenate([z, [1.0]])
        t /= np.linalg.norm(t)
        if prev is not None and np.dot(t, prev) < 0:
            t = -t
        return t

    def _corrector(x0, x, t, ds):
        """Newton on the bordered system from the predictor ``x``: (converged, x, iterations)."""
        pre = None
        for it in range(1, max_iter + 1):
            Psi, J, g = pre if pre is not None else psi_jac(x[:n] * s, x[n] * p_scale)
            r = np.dot(x - x0, t) - ds
            if sparse:
                # bordering (Keller): J~ a = -Psi, J~ b = g~; dp = -(r + t_W a) / (t_p - t_W b)
                try:
                    lu = spla.splu(sp.csc_matrix(J @ sp.diags(s)))
                    ab = lu.solve(np.column_stack([-Psi, g * p_scale]))
                except RuntimeError:
                    return False, x, it, None
                den = t[n] - np.dot(t[:n], ab[:, 1])
                if not np.isfinite(den) or den == 0.0:
                    return False, x, it, None
                dp = -(r + np.dot(t[:n], ab[:, 0])) / den
                dx = np.concatenate([ab[:, 0] - dp * ab[:, 1], [dp]])
            else:
                Jb = np.zeros((n + 1, n + 1))
                Jb[:n, :n] = J.toarray() * s[None, :]
                Jb[:n, n] = g * p_scale
                Jb[n, :] = t
                rhs = -np.concatenate([Psi, [r]])
                try:
                    dx = sla.solve(Jb, rhs)
                except sla.LinAlgError:
                    return False, x, it, None
            if not np.all(np.isfinite(dx)):
                return False, x, it, None
            x = x + dx
            if np.max(np.abs(dx)) <= tol:
                pre = psi_jac(x[:n] * s, x[n] * p_scale)
                if _scaled_residual(model, pre[0]) <= DEFAULT_RTOL:
                    return True, x, it, pre[1:]  # J, g at the converged point: its tangent
            else:
                pre = None
        return False, x, max_iter, None

    W = start.W.copy()
    p = getattr(start, parameter)
    t = tangent_at(W, p, None)
    if toward is not None:
        if np.dot(t, np.concatenate([(toward[0] - W) / s, [(toward[1] - p) / p_scale]])) < 0:
            t = -t
    elif t[-1] * direction < 0:
        t = -t
    Ps, Ws, its = [p], [W.copy()], [0]
    message = "completed"
    ok = True
    ds_full = ds if ds_max is None else max(float(ds_max), ds)
    for _ in range(n_steps):
        x0 = np.concatenate([W / s, [p / p_scale]])
        for _halving in range(6):  # a failed corrector halves the step (up to 5 times)
            converged, x, it, Jg = _corrector(x0, x0 + ds * t, t, ds)
            if converged:
                break
            ds *= 0.5
        if not converged:
            ok = False
            message = f"corrector did not converge after {len(Ps) - 1} steps (ds down to {ds:.3g})"
            break
        if ds_max is None or it <= fast_iter:
            ds = min(2.0 * ds, ds_full)
        W, p = x[:n] * s, x[n] * p_scale
        t = tangent_at(W, p, t, Jg)
        Ps.append(p)
        Ws.append(W.copy())
        its.append(it)
        if p_stop is not None and (p - p_stop) * direction >= 0:
            message = f"reached {parameter} = {p_stop:g}"
            break
        why = stop(p, W) if stop is not None else None
        if why:
            message = f"stopped: {why}"
            break
    return _arc_result(model, parameter, Ps, Ws, its, ok, message)


def _arc_result(model, parameter, Ps, Ws, its, ok, message) -> ArcLengthPath:
    Ps = np.array(Ps)
    Ws = np.array(Ws)
    dp = np.diff(Ps)
    limit = np.flatnonzero(np.sign(dp[1:]) != np.sign(dp[:-1])) + 1
    wn = np.array([model.nodal_deflection(Wi).ravel() for Wi in Ws])
    wmax = wn[np.arange(len(wn)), np.argmax(np.abs(wn), axis=1)] / model.h
    S = model.deflection_matrix(model.a / 2, model.b / 2)
    nbf = 4 * model.mesh.n_nodes
    wc = np.array([(S @ model.full_vector(Wi)[:nbf])[0] for Wi in Ws]) / model.h
    return ArcLengthPath(parameter, Ps, Ws, wmax, wc, np.array(its), limit, ok, message)
