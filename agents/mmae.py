r"""Which panel member flies: a multiple-model test on the sensors' likelihood.

Method
------
Multiple-model adaptive estimation (Magill, IEEE Trans. Autom. Control 10(4), 1965;
Maybeck, *Stochastic Models, Estimation and Control*, vol. 2, 1982, sec. 10.8): one Kalman
filter per member ``m`` of the family, each on that member's linear model, and the
innovations' Gaussian log-likelihood of each summed over time,

.. math::  \ell_m(k) = -\frac12 \sum_{j \le k} \big(\nu_{m,j}^T S_{m,j}^{-1} \nu_{m,j}
           + \ln\det 2\pi S_{m,j}\big),

so that ``exp(ell_m)`` is the density of the observed sensor sequence under ``m`` and the
posterior with a uniform prior is ``P(m | y) = exp(ell_m) / sum exp(ell)``.

The model of member ``m`` (exact for the linearised panel): between control instants the
panel follows its ROM linearised about its static state ``q_s,m(T, lambda)`` at the
interval's ``(T, lambda)`` (:func:`smahc_env.safety._state_matrix`: ``x' = A_m x``, ``x =
(q - q_s, q')``, in ``tau = omega0 t``), integrated as the environment does: ``nsub``
Newmark average-acceleration steps, which on a linear system are the trapezoidal rule, so
``Phi_m = [(I - h A/2)^{-1} (I + h A/2)]^{nsub}`` (``h`` the Newmark step in ``tau``). At
the interval's start the modal velocity takes the excitation's kick of covariance ``L_m
L_m^T`` (:func:`smahc_env.disturbance.excitation_factor`, the member's). The observation's
sensor components are ``y = (S_m q, S_m q' / v_s) + noise`` (:mod:`smahc_env.observations`,
the member's sensor matrix; white noise of the documented standard deviations ``w``,
``v``).

The test. For the true member ``m*`` the likelihood ratio ``exp(ell_m - ell_{m*})`` of any
other member is a nonnegative martingale of mean 1, so by Ville's inequality ``P(sup_k
(ell_m - ell_{m*}) >= ln(1/p)) <= p``: a member ``m`` is ruled out for the rest of the
episode when some member's log-likelihood exceeds its by ``ln(1/p)`` (the sequential
probability-ratio test of Wald, 1945, with a one-sided threshold), and the flying member
is ruled out with probability at most ``(M - 1) p`` over the whole episode, *if* its
model is the truth. It is not exactly (the panel is nonlinear, ``T`` is estimated, the
linearisation is taken at the interval's mean), so the guarantee is statistical and rests
on the model's fidelity: how often the flying member is ruled out, and how soon it gets
the highest posterior, was measured on the held-out episodes (docs/benchmark.md, section
13).
"""

from __future__ import annotations

import math

import numpy as np

from solver.errors import SmahcInputError

__all__ = ["MemberIdentifier", "MemberModel", "trapezoid_map"]


def trapezoid_map(A: np.ndarray, h: float, nsub: int) -> np.ndarray:
    """``[(I - h A/2)^{-1} (I + h A/2)]^{nsub}``: ``nsub`` Newmark average-acceleration
    steps of ``x' = A x`` (equal to the trapezoidal rule on a linear system), shape of
    ``A``."""
    n = A.shape[0]
    I = np.eye(n)
    F = np.linalg.solve(I - 0.5 * h * A, I + 0.5 * h * A)
    return np.linalg.matrix_power(F, int(nsub))


class MemberModel:
    """One member's linear model of the sensors (module docstring).

    Parameters
    ----------
    physics : PanelPhysics
    S : ndarray, shape (n_s, N)
        Sensor matrix (``w/h`` per unit ``q``).
    L : ndarray, shape (N, N)
        Excitation factor (kick covariance ``L L^T``).
    velocity_scale : float
    control_dt, dt : float
        Control interval and Newmark step (s).
    """

    def __init__(self, physics, S, L, *, velocity_scale: float, control_dt: float, dt: float):
        self.physics = physics
        self.S = np.asarray(S, dtype=float)
        self.N = self.S.shape[1]
        self.vs = float(velocity_scale)
        w0 = float(physics.rom.omega0)
        self.nsub = int(round(float(control_dt) / float(dt)))
        self.h = w0 * float(dt)
        n = self.N
        self.H = np.zeros((2 * self.S.shape[0], 2 * n))
        self.H[: self.S.shape[0], :n] = self.S
        self.H[self.S.shape[0]:, n:] = self.S / self.vs
        self.G = np.zeros((2 * n, 2 * n))
        LL = np.asarray(L, dtype=float)
        self.G[n:, n:] = LL @ LL.T
        self._key = None

    def matrices(self, T: float, lam: float):
        """``(x_s, Phi)``: the static state ``(q_s, 0)`` and the interval's map at ``(T,
        lambda)`` (memoised for the last key)."""
        from smahc_env.safety import _state_matrix

        key = (float(T), float(lam))
        if key != self._key:
            ph = self.physics
            dT = float(T) - float(ph.table.T_ref)
            q, _ = ph.static_state(dT, float(lam))
            A = _state_matrix(ph, dT, float(lam))
            xs = np.concatenate([q, np.zeros(self.N)])
            self._val = (xs, trapezoid_map(A, self.h, self.nsub))
            self._key = key
        return self._val


class MemberIdentifier:
    """A Kalman filter per member and the likelihood test between them (module docstring).

    Parameters
    ----------
    models : sequence of MemberModel
    tables : sequence of SafetyTable
        The members' safety rules (the controller keeps the least of those left).
    noise_w, noise_v : float
        Standard deviations of the sensor deflections and velocities (observation units).
    level : float
        ``p`` of the test, in (0, 1).
    burn_in : int
        Instants before the likelihoods are summed (0, the default: from the first interval
        on; the initial perturbation's transient is the most informative part of an
        episode, docs/benchmark.md, section 13).
    q0 : float
        Standard deviation of the initial ``q`` per mode (``w/h``); ``q'`` gets ``v_s q0``.
    """

    def __init__(self, models, tables, *, noise_w: float, noise_v: float, level: float = 1e-6,
                 burn_in: int = 0, q0: float = 0.01):
        self.models = list(models)
        self.tables = list(tables)
        if not self.models or len(self.models) != len(self.tables):
            raise SmahcInputError("members", f"needs as many models as tables, at least one "
                                  f"(got {len(self.models)}, {len(self.tables)})")
        for nm, v in (("noise_w", noise_w), ("noise_v", noise_v)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise SmahcInputError(nm, f"must be finite and > 0 (got {v})")
        if not (0.0 < float(level) < 1.0):
            raise SmahcInputError("level", f"must be in (0, 1) (got {level})")
        ns = self.models[0].H.shape[0] // 2  # deflections, then velocities
        self.R = np.diag([float(noise_w) ** 2] * ns + [float(noise_v) ** 2] * ns)
        self.level = float(level)
        self.threshold = math.log(1.0 / self.level)
        self.burn_in = int(burn_in)
        self.q0 = float(q0)
        self.reset()

    @classmethod
    def from_env(cls, env, **kwargs) -> MemberIdentifier:
        """The family of ``env`` (its members' physics, sensors, excitation and rules)."""
        from smahc_env.disturbance import excitation_factor
        from smahc_env.observations import snap_sensors

        base = env.unwrapped
        core = base.core
        p = base.params
        if p.excitation is None or p.sensor_noise is None:
            raise SmahcInputError("excitation", "the member test needs v1's excitation and "
                                  "sensor noise")
        phys = [core.nominal_physics] if core.family is None else \
            [m.physics for m in core.family]
        models = []
        for ph in phys:
            _, S = snap_sensors(ph.rom, p.sensors)
            L = excitation_factor(ph.rom.w_nodes, ph.MA[0], p.excitation.rms)
            models.append(MemberModel(ph, S, L, velocity_scale=p.velocity_scale,
                                      control_dt=p.control_dt, dt=p.dt))
        return cls(models, core.member_safety_tables(), noise_w=p.sensor_noise.w,
                   noise_v=p.sensor_noise.v, **kwargs)

    def reset(self) -> None:
        """Forget the episode (call before its first :meth:`observe`)."""
        M = len(self.models)
        self.ll = np.zeros(M)
        self.admissible = [True] * M
        self.ruled_out_at = [math.nan] * M
        self.k = 0
        self._x = None
        self._P = None
        self._pending = None
        self._prev = None

    def posterior(self) -> np.ndarray:
        """``P(m | y)`` under a uniform prior, shape (M,)."""
        z = self.ll - np.max(self.ll)
        w = np.exp(z)
        return w / w.sum()

    def observe(self, obs) -> None:
        """Keep this instant's observation (its first ``2 n_s`` components) for the next
        :meth:`update`."""
        self._pending = np.asarray(obs, dtype=float)[: self.R.shape[0]].copy()

    def start(self, y, T: float, lam: float) -> None:
        """Initialise every filter at the reset's observation ``y`` and ``(T, lambda)``."""
        n = self.models[0].N
        self._x, self._P = [], []
        for mdl in self.models:
            xs, _ = mdl.matrices(T, lam)
            x = xs.copy()
            P = np.diag([self.q0 ** 2] * n + [(mdl.vs * self.q0) ** 2] * n)
            x, P, _ = self._correct(mdl, x, P, y)
            self._x.append(x)
            self._P.append(P)
        self._prev = (float(T), float(lam))
        self.k = 0

    def step(self, y, T: float, lam: float) -> bool:
        """One control interval: predict every filter over it (linearised at the mean of
        the last and this instant's ``(T, lambda)``), correct with ``y``, sum the
        likelihoods after ``burn_in``, apply the test. Returns whether a member was ruled
        out now."""
        if self._x is None:
            raise SmahcInputError("identifier", "step before start")
        T0, l0 = self._prev
        Th, lh = 0.5 * (T0 + float(T)), 0.5 * (l0 + float(lam))
        self.k += 1
        lls = np.zeros(len(self.models))
        for m, mdl in enumerate(self.models):
            xs, Phi = mdl.matrices(Th, lh)
            x = xs + Phi @ (self._x[m] - xs)
            P = Phi @ (self._P[m] + mdl.G) @ Phi.T
            x, P, lls[m] = self._correct(mdl, x, P, y)
            self._x[m], self._P[m] = x, P
        self._prev = (float(T), float(lam))
        if self.k <= self.burn_in:
            return False
        self.ll += lls
        return self._test()

    def _correct(self, mdl, x, P, y):
        H = mdl.H
        nu = np.asarray(y, dtype=float) - H @ x
        Sv = H @ P @ H.T + self.R
        Sv = 0.5 * (Sv + Sv.T)
        c = np.linalg.cholesky(Sv)
        a = np.linalg.solve(c, nu)
        ll = -0.5 * float(a @ a) - float(np.sum(np.log(np.diag(c)))) \
            - 0.5 * nu.size * math.log(2.0 * math.pi)
        K = np.linalg.solve(Sv, H @ P).T
        x = x + K @ nu
        IKH = np.eye(P.shape[0]) - K @ H
        P = IKH @ P @ IKH.T + K @ self.R @ K.T
        return x, 0.5 * (P + P.T), ll

    def _test(self) -> bool:
        best = max(self.ll[m] for m, ok in enumerate(self.admissible) if ok)
        out = [ok and best - self.ll[m] >= self.threshold for m, ok in enumerate(self.admissible)]
        if not any(out):
            return False
        for m, o in enumerate(out):
            if o:
                self.admissible[m] = False
                self.ruled_out_at[m] = self.k
        return True

    def update_from_info(self, info, lag_estimate) -> bool:
        """The controller's call at an instant: the observation kept by :meth:`observe`,
        ``T`` the middle of the lag identifier's range (``lag_estimate``), ``lambda``
        from ``info``. Returns whether a member was ruled out now."""
        if self._pending is None:
            return False
        T = 0.5 * (lag_estimate.T_low + lag_estimate.T_high)
        lam = float(info["lambda"])
        y, self._pending = self._pending, None
        if self._x is None:
            self.start(y, T, lam)
            return False
        return self.step(y, T, lam)
