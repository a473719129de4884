"""Frequency-domain flutter boundary at elevated temperatures (formulation secs. 3, 6).

The package's modules: :mod:`~solver.flutter.aeroelastic` (operators, linearisation,
eigen-solvers), :mod:`~solver.flutter.criteria` (criteria, :class:`FlutterResult`),
:mod:`~solver.flutter.aerostatic` (the static state along ``lambda``),
:mod:`~solver.flutter.roots` (bracketing, Illinois), :mod:`~solver.flutter.boundary`
(:func:`flutter_boundary`), :mod:`~solver.flutter.sweep` (over ``lambda`` and over
temperature), the stability driver along ``lambda`` :mod:`~solver.flutter.stability`
(issue 20), its result :mod:`~solver.flutter.intervals` and the map over temperature
:mod:`~solver.flutter.stability_map`. The public names are re-exported here.

At the converged aerostatic state ``W_s(T, lambda)`` the motion is linearised,
``K_t = K_tan(W_s) + lambda A_a``, the membrane DOFs are condensed,
``Kbar = K_t,bb - K_t,bm K_t,mm^-1 K_t,mb``, and ``Kbar phi = kappa M_b phi`` is
solved (paper Eqs. 19-27). In nondimensional form ``kbar = kappa / omega0^2`` and,
with motion ``~ exp(Omega t)``, ``kappa = -(Omega^2 + g_a omega0 Omega)``:

    Omega / omega0 = (-g_a +- sqrt(g_a^2 - 4 kbar)) / 2 .

Criteria (over the lowest ``n_modes`` eigenvalues, ordered by ``Re kbar``; a complex
eigenvalue counts only when its conjugate partner is among them too, so a pair that
straddles the window is left out):

* ``coalescence`` (the paper's ``lambda_cr``): the smallest ``lambda`` at which two
  eigenvalues merge and become complex, ``|Im kbar| > im_tol |kbar|``.
* ``damped`` (what a time integration sees): some eigenvalue has
  ``Im(kbar)^2 > g_a^2 Re(kbar)``, i.e. ``Re(Omega) > 0``, with ``g_a = sqrt(lambda C_a)``.
* ``divergence``: a real eigenvalue ``kbar < 0``.

Restricting the criteria to the lowest few modes avoids the trap of formulation
sec. 6: with many DOFs, nearly degenerate *higher* modes merge at very small
``lambda`` with a tiny imaginary part (``paper-plate`` at ``dT = 10``: modes 6 and 7
near ``kbar = 10490`` merge at ``lambda = 39`` with ``|Im kbar| / |kbar| < 2e-3``);
aerodynamic damping suppresses them, but a pure coalescence test would call them
flutter. The result names the pair that merged.

Algorithm (``scan="grid"``; the default ``scan="intervals"`` is :mod:`solver.flutter.stability`)
------------------------------------------------------------------------------------------
Every criterion is the sign of a smooth *margin* (:class:`Indicators`): for the
coalescence, ``max_j -Re[(k_{j+1} - k_j)^2] / (|k_j| + |k_{j+1}|)^2 - im_tol^2`` over
adjacent pairs (the discriminant of the merging pair, analytic through the merge);
for the damped criterion ``max_j (Im k_j^2 - g_a^2 Re k_j) / |k_j|^2 - im_tol^2``;
for divergence ``-min Re k_j / max|k|`` over the real eigenvalues.

1. The aerostatic state is continued on the grid ``0, lam_step, ...`` (each state
   starts from the nearest converged one with a secant predictor; a state that still
   balances the new load, such as the flat state of an unbuckled flat panel, is reused
   without a Newton solve), and the margins are evaluated with the projected problem
   (:class:`ProjectedEigs`: lowest ``n_basis`` in-vacuo modes of the state plus 4
   aerodynamic Krylov vectors) until they change sign.
2. Each bracket is shrunk on the projected problem by the Illinois (modified
   regula-falsi) method with steps kept ``0.49 tol`` inside the bracket, so that a
   bracket of width ``<= tol`` closes two evaluations after the estimate has
   converged; bisection takes over when a step does not halve the bracket.
3. The estimate is verified with the full condensed eigenproblem
   (:func:`aeroelastic_eigs`: dense ``eigvals`` for ``n_b <= 400``, shift-invert
   Arnoldi above), first at ``estimate -+ 0.49 tol`` (usually already a bracket),
   otherwise by secant steps to a full-problem bracket and the same Illinois shrink.
   The reported boundary is the linear interpolation of the margin inside the final
   full-problem bracket ``[lo, hi]``, ``hi - lo <= tol`` (``FlutterResult.bracket``).

The tangent's lambda-free part ``K_tan(W)`` and its condensation are computed once per
static state (``A_a`` lives in the bending block only, so ``Kbar(lambda) =
Kbar_tan + lambda A_a`` exactly), ``K_mm`` is factorised once per temperature (it
depends on ``dT`` only: ``K_mm = int B_m' A B_m dA``), and the whole solver runs with
one BLAS thread (:func:`solver.flutter_kernels.blas_threads`).

Aerostatic branches of flat panels
----------------------------------
Above its buckling temperature a flat panel starts on the postbuckled branch. Under
the aerostatic load ``lambda A_a W_b`` that branch either rejoins the flat state
(``paper-plate`` at ``dT = 25``: the flow restabilises the flat state at
``lambda ~ 108``) or, from ``dT ~ 27.7`` on, ends at a fold (``dT = 30``:
``lambda = 138.5``, where its lowest real ``kbar`` reaches 0; confirmed by
:func:`solver.static.arc_length_path`). The flat state is always an equilibrium of a flat panel
with a symmetric layup, but it is a valid continuation only when it is *stable* there
(no divergence, no coalescence and no damped instability among the lowest modes). At
``dT = 30`` it is not: its two lowest eigenvalues have merged into a complex pair
with negative real part (``kbar = -76 +- 102 i`` at ``lambda = 140``), so past the fold
no stable static state exists (snap-through into a dynamic motion). With the default
``scan="intervals"`` (:mod:`solver.flutter.stability`, issue 20) such a point is a ``fold``
boundary located by arc length (``lambda_fold``, 138.51 at ``dT = 30``); with
``scan="grid"`` (the former driver, described above) it is reported
``static_not_converged`` with ``lambda_static_limit`` (the last converged ``lambda`` on
the branch, a lower bound of the fold within ``min(tol/2, 0.5)`` of the last failure;
0.08 below the arc-length limit point at ``dT = 30``), never with a boundary taken on
another branch. The same holds for curved panels whose aerostatic branch snaps
(``paper-shell-1`` at ``dT = 45``: ``lambda ~ 227``, where the interval scan also follows
the arc-length path onto the branch the panel snaps onto).

The grid driver evaluates the margins on the grid only and ends the scan at a failed
static step; it can walk over a window of instability narrower than ``lam_step`` and it
misses the converged states between the last grid point and a failure (issue 20). The
interval scan (:func:`solver.flutter.stability.stability_along_lambda`) is the default.
"""

from .aeroelastic import (
    DENSE_MAX,
    EIG_METHODS,
    Linearisation,
    ProjectedEigs,
    aero_damping,
    aeroelastic_eigs,
    growth_rates,
)
from .aerostatic import initial_static_state
from .boundary import flutter_boundary, result_from_scan
from .criteria import CRITERIA, FlutterResult, Indicators, indicators
from .intervals import KINDS, StabilityInterval, StabilityScan
from .stability import stability_along_lambda
from .stability_map import StabilityMap, stability_map
from .sweep import FlutterSweep, boundary_over_temperature, flutter_sweep

__all__ = [
    "CRITERIA",
    "DENSE_MAX",
    "EIG_METHODS",
    "FlutterResult",
    "FlutterSweep",
    "KINDS",
    "Indicators",
    "Linearisation",
    "ProjectedEigs",
    "StabilityInterval",
    "StabilityMap",
    "StabilityScan",
    "aero_damping",
    "aeroelastic_eigs",
    "boundary_over_temperature",
    "flutter_boundary",
    "flutter_sweep",
    "growth_rates",
    "indicators",
    "initial_static_state",
    "result_from_scan",
    "stability_along_lambda",
    "stability_map",
]
