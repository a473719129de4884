r"""Online flutter-margin estimator: the damping of the least-damped pole from the sensors.

Method
------
Damping identification from the random response, as in flight flutter testing: an
autoregressive model of the sensor signal fitted by recursive least squares with
exponential forgetting (Ljung, *System Identification: Theory for the User*, 2nd ed.
1999, sec. 11.2; for flutter-test damping estimation from turbulence response e.g.
Cooper, Emmett & Wright, "Flutter test damping estimation", J. Aircraft 30(4), 1993).

Under v1 the panel is kicked by a white velocity kick at every control instant
(:mod:`smahc_env.disturbance`), and between kicks its linearised state follows ``x_{k+1}
= Phi x_k``, ``Phi = exp(A Delta)`` (:mod:`smahc_env.safety`, step 2). Sampled at the
control instants, each sensor ``y_i,k = S_i q_k + v_i,k`` is therefore an ARMA process
whose autoregressive polynomial is the characteristic polynomial of ``Phi``: the same for
every sensor, with poles ``z = exp(s Delta)``. The panel's modes (near 200 Hz) alias at
the sampling rate of 100 Hz, but the moduli ``|z| = exp(-alpha Delta)`` keep the decay
rates ``alpha = -Re s``: the least-damped pole is the root of largest modulus.

The estimator fits one AR(p) polynomial to the *first differences* of all sensors at once
(the sensors share the poles; differencing removes the slowly moving static deflection,
the intercept per sensor what is left of it), with the forgetting factor ``ff`` per
control instant (memory ``1 / (1 - ff)`` instants). Its outputs at each instant:

* ``rho``: the largest root modulus of the fitted polynomial (clipped to [0, 1]);
* ``alpha = -ln(rho) / Delta`` (1/s): the estimated decay rate of the least-damped pole;
* ``sd_alpha``: its standard deviation from the RLS covariance (``sigma_e^2 P``) by the
  delta method (a finite-difference gradient of ``rho`` in the coefficients).

The *margin* it offers is the damping itself: ``alpha`` falls to 0 at the flutter boundary
(``lambda_cr``) and is about ``alpha_s`` on the safety rule ``lambda_s`` of
:mod:`smahc_env.safety`; the observation feature (``"damping"`` in the environment's
``observation``) is ``alpha Delta = -ln(rho)``, the decay per control interval.

It reads only the noisy sensor deflections of the observation at the control instants
(what an agent sees), so it is causal; its own state is deterministic given them (no draws).
What was measured (bias, scatter and lag against the linearisation's true ``alpha`` on the
held-out panel members) is in docs/benchmark.md, section 12.
"""

from __future__ import annotations

import numpy as np

from smahc_env.observations import DampingEstimate, DampingEstimator

__all__ = ["DampingEstimate", "DampingEstimator", "true_decay_rate"]


def true_decay_rate(physics, T: float, lam: float) -> float:
    """``alpha`` (1/s) of the least-damped pole of the linearisation of ``physics`` at
    ``(T, lambda)`` (:func:`smahc_env.safety._state_matrix`, in ``tau = omega0 t``,
    converted with ``omega0``): ``-max Re eig(A) omega0``; negative beyond flutter."""
    from smahc_env.safety import _state_matrix

    dT = float(T) - float(physics.table.T_ref)
    A = _state_matrix(physics, dT, float(lam))
    return float(-np.max(np.linalg.eigvals(A).real) * physics.rom.omega0)
