"""Full-order time integration of the FE equations of motion (issue 32).

The reference for the reduced-order model in the nonlinear range: the FE model of
:mod:`solver.model` (von Karman / Marguerre internal force and consistent tangent,
thermal and SMA recovery loads, the boundary conditions) with first-order piston theory,
integrated in time without modal reduction.

Modules
-------
``solver.transient.newmark``
    :class:`~solver.transient.newmark.FullOrderIntegrator`: HHT-alpha / Newmark average
    acceleration, Newton at every step with the consistent tangent, a reused (modified
    Newton) sparse factorisation, per-step residual and energy diagnostics.
``solver.transient.simulate``
    :func:`~solver.transient.simulate.simulate_full` (the contract of
    :func:`solver.rom.simulate.simulate`: status, regime, growth rate, LCO amplitude,
    notes) and :func:`~solver.transient.simulate.full_order_onset` (the time-domain
    flutter onset by bisection on the growth of a small perturbation).
``solver.transient.compare``
    ROM against full order: limit cycles on the flat family (:func:`~solver.transient.
    compare.lco_comparison`), the snap-through ``lambda`` of a slow sweep against the
    static fold, the motion inside and just outside a heated shell's window.
``solver.transient.certificate``
    The ROM's nonlinear certificate (``smahc rom --nonlinear``): limit cycles at factors
    of the FE damped boundary, the basis enriched with in-vacuo modes while they differ
    by more than 3 %, or the ROM flagged; cached.
``solver.transient.sweep``
    A slow sweep of ``lambda`` in time (full order and ROM) and the detection of the snap.

Nothing is imported here (the package ``__init__`` files import nothing heavy).
"""
