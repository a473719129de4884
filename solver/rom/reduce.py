r"""The exact cubic reduced-order model of the FE panel (formulation sec. 7, paper Eq. 15).

This module holds the temperature grid, the builder (:func:`build_reduced_model`, with the
certified enrichment), :func:`reduce_model` (through the cache) and the interpolation error
check. The pieces it assembles: the basis (:mod:`solver.rom.basis`), the condensation and
the coefficients at one temperature (:mod:`solver.rom.coefficients`), and the result type
:class:`~solver.rom.model.ReducedModel` (:mod:`solver.rom.model`). The derivation below
covers all of them.

Reduction
---------
Basis ``Phi`` (``n_b x N``): the ``n_modes`` lowest in-vacuo modes of the panel
(:func:`solver.buckling.natural_modes` about the membrane state ``W_b = 0``,
``f_m = 0`` at the basis temperature ``basis_dT``; for a flat panel that is the
prebuckling state, at ``dT = 0`` the undeformed panel), optionally followed by
static-deflection shapes (FE static states ``W_b`` at given ``(dT, lambda)`` or
given vectors), Gram-Schmidt orthogonalised in the ``M_b`` inner product against
the modes. Every column is scaled so that its largest nodal ``|w|`` is ``h``, with
that node's ``w`` positive: ``q_i`` reads as an amplitude over ``h``.

With ``W_b = Phi q`` the generalised strain ``e = [eps0; kappa]`` at every
quadrature point is (sec. 1, Marguerre + von Karman)

    eps0 = B_m W_m + (Theta_o + 1/2 Theta(w)) G W_b,     kappa = B_b W_b,

i.e. ``e_b1 q + e_b2(q, q)`` plus the membrane part ``B_m W_m``. The membrane
equation ``f_m = int B_m' N dA = 0`` is linear in ``W_m``:

    K_mm W_m = -(G0 + G1 q + G2(q, q)),   K_mm = int B_m' A B_m dA,
    G0 = -int B_m' (N_T - N_r) dA,  G1 = int B_m' (A e_b1,m + B e_b1,k) dA,
    G2 = int B_m' A e_b2 dA,

so the condensation is exact: ``W_m(q) = u0 + U1 q + U2(q, q)``, and
``e(q) = e0 + E1 q + E2(q, q)`` exactly (``E2`` has membrane rows only). The
condensed potential ``V(q) = U(Phi q, W_m(q)) = sum_p w_p [1/2 e'C e - e's0]``
is then an exact quartic, and, because ``f_m = 0``, its gradient is the
projected FE force ``r(q) = Phi' f_b(Phi q, W_m(q))``. With
``s_0 = C e0 - s0`` (resultants at ``q = 0``):

    r0       = sum_p w_p E1' s_0
    K1       = sum_p w_p [E1' C E1 + 2 s_0,m . E2]                       (symmetric)
    K2_ijk   = T3_i|jk + T3_j|ik + T3_k|ij,      T3_i|jk = sum_p w_p (C E1_i)_m . E2_jk
    K3_ijkl  = 4/3 (T4_ij|kl + T4_ik|jl + T4_il|jk),  T4_ij|kl = 1/2 sum_p w_p E2_ij' A E2_kl

    r(q) = r0 + K1 q + K2(q, q) + K3(q, q, q),
    V(q) - V(0) = r0 q + 1/2 q'K1 q + 1/3 K2(q,q,q) + 1/4 K3(q,q,q,q).

``K2`` and ``K3`` are evaluated at the sorted index tuple of every entry, so they
are *bitwise* fully symmetric (the Newmark kernel's packing relies on it). All
sums over the ``P = n_elements x n_gauss^2`` points are batched matrix products
(``(3P, N(N+1)/2)`` blocks over the unique index pairs); nothing is fitted.

Certified bases (issue 21)
--------------------------
``reduce_model(..., certify_dT=[...])`` compares the ROM's own linear flutter boundaries
(every eigenvalue of the basis, along ``lambda``) with the FE ones at those temperatures
(:mod:`solver.rom.certificate`), stores the comparison in :attr:`ReducedModel.certificate`
and, while it fails, enlarges the basis: first the FE flutter mode ``("flutter", dT)`` and
the FE aerostatic state at the FE boundary ``("aerostatic", dT)`` at each failing
temperature, then two in-vacuo modes at a time, up to ``max_basis``; a ROM that still
fails is returned with a warning on stderr. The measured effect of each choice is in
``docs/rom-basis.md`` (flutter + aerostatic shapes: within 2e-4 of the FE boundary on the
validation family, where in-vacuo modes alone needed N >= 16 on a flat square plate).

Nondimensional form
-------------------
Time ``tau = omega0 t`` (``omega0 = sqrt(D110 / (rho h a^4))``); every term is
divided by ``m_ref omega0^2`` with the reference modal mass
``m_ref = rho_h a b h^2`` (kg m^2; ``rho_h`` at ``T_ref``):

    Mq q'' + g_a Mq q' + r(q; dT) + lambda (Aq q + pq) = 0,   g_a = sqrt(lambda C_a)

    Mq = Phi' M_b Phi / m_ref,  Aq = Phi' A_a Phi / (m_ref omega0^2),
    pq = Phi' P_sal / (m_ref omega0^2),  r = Phi' f_b / (m_ref omega0^2).

The linearised ROM's frequencies ``sqrt(eig(K1, Mq))`` are ``omega / omega0``, the
FE ``natural_modes(...).omega_nondim`` (exactly, for the basis modes at the basis
temperature).

Temperature
-----------
``C(dT)`` and ``s0(dT)`` (``A, B, D, N_T, N_r``) enter ``u0, U1, U2`` and every
coefficient, so the coefficients are computed exactly on a grid of temperature
rises ``dT_grid`` and interpolated linearly in between (:meth:`ReducedModel.coefficients`).
The default grid (:func:`default_dT_grid`) is ``-20 .. 200 C`` every ``2.5 C`` plus
the knots of the Nitinol PCHIP tables (``T_knot - T_ref``) and, when ``A_s`` lies in the
range, the pair ``A_s - T_ref - 1e-3`` / ``A_s - T_ref`` bracketing the jump of ``N_T``
at ``A_s`` (martensite below, austenite at and above), so that the interpolation never
differences across the jump except inside that 1e-3 C interval.

Measured interpolation error (:func:`interpolation_error`: max over the grid's
mid-points and 4 random ``q`` with ``|q_i| <= 1`` of ``|r_interp - r_exact| / |r_exact|``
(2-norms), default grid, paper's 8 x 8 bilinear mesh):

=====================  ===========  ===========  ==============================
preset                 N = 12       N = 16       where (N = 12)
=====================  ===========  ===========  ==============================
paper-plate            2.6e-6       1.4e-6       dT = 198.75 C
paper-shell-1          4.1e-6       1.2e-6       dT = 198.75 C
paper-smahc-plate      2.9e-4       1.5e-4       dT = 1.25 C (1.1e-4 elsewhere)
paper-smahc-shell-1    2.4e-4       1.5e-4       dT = 1.25 C (9.1e-5 elsewhere)
=====================  ===========  ===========  ==============================

The SMAHC panels' error peaks just above ``A_s = T_ref = 21 C``, where the hybrid
lamina's regime changes (a kink in ``dT``) and the recovery stress rises steeply (0 to
30 MPa over 4 C); elsewhere it stays below 1.1e-4. Stated bound: 3e-4 (SMAHC), 5e-6
(composite) for these presets at N = 12 on the default grid (reproduce with
``scripts/rom_convergence.py --interp``). Refine ``dT_grid`` where a
smaller error is needed.

Convergence in N (``scripts/rom_convergence.py``, 8 x 8 mesh, default grid): error of the
static ``w_max/h`` against the FE static path, modes only:

===================  ========  ========  ========  ========
case                 N = 4     N = 8     N = 12    N = 16
===================  ========  ========  ========  ========
paper-plate, 40 C    -0.44 %   +0.75 %   +0.49 %   -0.04 %
paper-plate, 60 C    +0.85 %   +0.91 %   +0.42 %   +0.01 %
paper-shell-1, 20 C  +2.71 %   -0.37 %   -0.04 %   -0.04 %
paper-shell-1, 60 C  +2.63 %   +0.02 %   +0.16 %   -0.15 %
===================  ========  ========  ========  ========

The default ``n_modes = 12`` is within 1 % (0.5 %) on both panels without static shapes;
N = 8 is the smallest that stays within 1 % for both. Adding two static shapes (FE states
at 30 and 90 C, not the test temperatures) brings N = 4 + 2 within 0.14 %.

Cost (measured, paper-smahc-plate, 8 x 8, default grid of 106 temperatures, one BLAS
thread): 1.5 s CPU to build at N = 12, 2.9 s at N = 16 (about 10-20 ms per temperature).
With a multi-threaded OpenBLAS on a loaded 2-core machine the small products ran 10x
slower (thread contention): ``OPENBLAS_NUM_THREADS=1`` is recommended. The cache
(:mod:`solver.rom.cache`) makes later builds a file read.

Symbols
-------
=============  ========================================================  ==========
``Phi``        basis, columns scaled to max nodal ``|w| = h``            m
``q``          modal amplitudes (``w / h`` per unit ``q_i``)              -
``W_m(q)``     condensed membrane DOFs ``u0 + U1 q + U2(q, q)``           m
``e, s0, C``   generalised strain, ``[N_T - N_r; M_T - M_r]``, ``[[A,B],[B,D]]``
``m_ref``      ``rho_h a b h^2``                                          kg m^2
``omega0``     ``sqrt(D110 / (rho_h a^4))``                               rad/s
``C_a``        aerodynamic damping parameter (``mu/M`` for ``M >> 1``)   -
=============  ========================================================  ==========
"""

from __future__ import annotations

import dataclasses

import numpy as np

from solver.errors import ConvergenceError, SmahcInputError
from solver.rom.basis import Basis, _nodal_w, _static_shape_specs, modal_basis
from solver.rom.coefficients import coefficients_at, reduction_operators
from solver.rom.model import ReducedModel

__all__ = [
    "default_dT_grid",
    "interpolation_error",
    "reduce_model",
]

#: Largest basis the certificate's enrichment builds (:func:`build_reduced_model`).
DEFAULT_MAX_BASIS = 24

#: Width (deg C) of the grid interval placed just below ``A_s`` (the ``N_T`` jump).
JUMP_WIDTH = 1e-3


# ----------------------------------------------------------------------------- temperature grid
def _sma_knots(config) -> list[float]:
    sma = getattr(config, "sma", None)
    if sma is None:
        return []
    return [float(t) for t in sma.modulus.T] + [float(t) for t in sma.recovery.T]


def default_dT_grid(config, lo: float = -20.0, hi: float = 200.0, step: float = 2.5
                    ) -> np.ndarray:
    """Default temperature-rise grid of the ROM coefficients (deg C).

    ``lo .. hi`` every ``step``, plus the Nitinol table knots ``T_knot - T_ref`` and
    the pair ``A_s - T_ref - JUMP_WIDTH``, ``A_s - T_ref`` (the ``N_T`` jump) when they
    lie inside ``(lo, hi)`` and ``A_s != T_ref`` (at ``A_s = T_ref`` both regimes give
    ``N_T = N_r = 0`` at ``dT = 0``: a kink, not a jump, and ``0`` is a grid point).

    Parameters
    ----------
    config : PanelConfig
    lo, hi, step : float
        Range and spacing (deg C).

    Returns
    -------
    ndarray, shape (nT,)
        Strictly increasing.
    """
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise SmahcInputError("dT_grid", f"need finite lo < hi (got {lo}, {hi})")
    if not (np.isfinite(step) and step > 0):
        raise SmahcInputError("dT_grid", f"step must be positive (got {step})")
    n = int(np.floor((hi - lo) / step + 1e-9))
    pts = list(lo + step * np.arange(n + 1))
    if pts[-1] < hi - 1e-9:
        pts.append(hi)
    T_ref = float(config.T_ref)
    pts += [t - T_ref for t in _sma_knots(config) if lo < t - T_ref < hi]
    pts = np.unique(np.round(np.asarray(pts, dtype=float), 9))
    sma = getattr(config, "sma", None)
    if (sma is not None and sma.A_s != T_ref
            and lo < sma.A_s - T_ref - JUMP_WIDTH and sma.A_s - T_ref < hi):
        # the austenite side: smallest dT with T_ref + dT >= A_s (laminate's test)
        d_hi = float(sma.A_s - T_ref)
        while T_ref + d_hi < sma.A_s:
            d_hi = float(np.nextafter(d_hi, np.inf))
        d_lo = d_hi - JUMP_WIDTH
        pts = pts[np.abs(pts - d_hi) > 2 * JUMP_WIDTH]
        pts = np.unique(np.concatenate([pts, [d_lo, d_hi]]))
    return pts


def _check_grid(dT_grid) -> np.ndarray:
    try:
        g = np.array(dT_grid, dtype=float).ravel()
    except (TypeError, ValueError):
        raise SmahcInputError("dT_grid", "must be an array of numbers") from None
    if g.size < 1:
        raise SmahcInputError("dT_grid", "needs at least one temperature")
    if not np.all(np.isfinite(g)):
        raise SmahcInputError("dT_grid", "must be finite")
    if g.size > 1 and not np.all(np.diff(g) > 0):
        raise SmahcInputError("dT_grid", "must be strictly increasing")
    return g


# ----------------------------------------------------------------------------- builder
def _as_model(config_or_model):
    from solver.model import PanelModel, build_model

    if isinstance(config_or_model, PanelModel):
        return config_or_model
    return build_model(config_or_model)


def basis_options(n_modes: int, basis_dT: float, static_shapes, model, certify_dT=None,
                  tolerance=None, max_basis=None) -> dict:
    """The JSON-able basis options that enter the cache key."""
    specs = _static_shape_specs(static_shapes, model.n_b, model.n)
    opts = {"n_modes": int(n_modes), "basis_dT": float(basis_dT),
            "static_shapes": [d for d, _ in specs]}
    if certify_dT is not None:
        opts["certify"] = {"dT": [float(x) for x in certify_dT], "tolerance": float(tolerance),
                           "max_basis": int(max_basis)}
    return opts


def _check_certify(certify_dT, tolerance, max_basis, grid):
    if certify_dT is None:
        return None, tolerance, max_basis
    try:
        temps = sorted({float(x) for x in np.atleast_1d(np.asarray(certify_dT, dtype=float))})
    except (TypeError, ValueError):
        raise SmahcInputError("certify_dT", "must be a sequence of temperature rises") from None
    if not temps or not all(np.isfinite(temps)):
        raise SmahcInputError("certify_dT", "needs at least one finite temperature rise")
    if temps[0] < grid[0] or temps[-1] > grid[-1]:
        raise SmahcInputError("certify_dT", f"{temps} C must lie inside the ROM's grid "
                              f"[{grid[0]:g}, {grid[-1]:g}] C")
    if not (np.isfinite(tolerance) and 0 < tolerance < 1):
        raise SmahcInputError("tolerance", f"must be in (0, 1) (got {tolerance})")
    return temps, float(tolerance), int(max_basis)


def _assemble(model, basis, grid, key, progress=None, certificate=None) -> ReducedModel:
    """The :class:`ReducedModel` of ``basis`` on ``grid`` (coefficients computed exactly)."""
    from solver.config import config_hash

    Phi = basis.Phi
    ops = reduction_operators(model, Phi)
    N, nT = Phi.shape[1], grid.size
    K1 = np.empty((nT, N, N))
    K2 = np.empty((nT, N, N, N))
    K3 = np.empty((nT, N, N, N, N))
    r0 = np.empty((nT, N))
    for t, dT in enumerate(grid):
        co = coefficients_at(ops, model, float(dT))
        K1[t], K2[t], K3[t], r0[t] = co.K1, co.K2, co.K3, co.r0
        if progress is not None:
            progress(t + 1)
    m_ref = model.rho_h * model.a * model.b * model.h**2
    fs = m_ref * model.omega0**2
    Mq = Phi.T @ (model.M_b @ Phi) / m_ref
    Mq = 0.5 * (Mq + Mq.T)
    Aq = Phi.T @ (model.A_a @ Phi) / fs
    pq = Phi.T @ model.P_sal / fs
    w_nodes = np.stack([_nodal_w(model, Phi[:, i]) for i in range(N)], axis=-1) / model.h
    S = model.deflection_matrix(model.a / 2, model.b / 2)
    nbf = 4 * model.mesh.n_nodes
    full = np.zeros((model.full_vector(model.zeros()).size, N))
    full[model.free[: model.n_b]] = Phi
    w_center = (S @ full[:nbf])[0] / model.h
    cfg = model.config
    return ReducedModel(
        config_hash=config_hash(cfg), key=key, config_name=str(getattr(cfg, "name", "")),
        n_modes=basis.n_modes, dT_grid=grid, Mq=Mq, Aq=Aq, pq=pq, K1=K1, K2=K2, K3=K3, r0=r0,
        omega0=model.omega0, mu_over_M=float(cfg.aero.C_a), a=model.a, b=model.b, h=model.h,
        H=model.H, T_ref=float(cfg.T_ref), rho_h=model.rho_h, D110=model.D110,
        w_nodes=w_nodes, w_center=w_center, basis=Phi, basis_info=basis.info,
        certificate=certificate or {},
    )


def build_reduced_model(model, n_modes: int = 12, dT_grid=None, basis_dT: float = 0.0,
                        static_shapes=(), key: str = "", progress=None, *, certify_dT=None,
                        tolerance: float | None = None,
                        max_basis: int = DEFAULT_MAX_BASIS, warn: bool = True) -> ReducedModel:
    """Build a :class:`ReducedModel` (no cache): basis, operators, coefficients on the grid.

    Parameters as :func:`reduce_model`; ``model`` is a PanelModel; ``progress`` is called
    with the number of grid temperatures done.
    """
    from solver.rom.certificate import DEFAULT_TOLERANCE, certify, warn_if_failed

    grid = default_dT_grid(model.config) if dT_grid is None else _check_grid(dT_grid)
    tolerance = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    temps, tolerance, max_basis = _check_certify(certify_dT, tolerance, max_basis, grid)
    basis = modal_basis(model, n_modes, basis_dT, static_shapes)
    if temps is None:
        return _assemble(model, basis, grid, key, progress)
    # enrichment: certify a trial ROM on the certified temperatures only (exact there),
    # add in-vacuo modes two at a time until it passes or the basis reaches max_basis
    fe_results: dict = {}
    steps = []
    m = int(n_modes)
    shapes = list(static_shapes or ())
    while True:
        trial = _assemble(model, basis, np.asarray(temps, float), key)
        cert = certify(trial, model, temps, tolerance=tolerance, fe_results=fe_results)
        steps.append({"N": trial.N, "n_modes": m, "passed": cert.passed,
                      "worst_rel_diff": _finite_or_none(cert.worst_rel_diff),
                      "static_shapes": len(basis.info["static_shapes"])})
        if cert.passed:
            break
        failing = [e["dT"] for e in cert.entries if not e["passed"]]
        have = {(s[0], float(s[1])) for s in shapes if isinstance(s, tuple | list)
                and len(s) == 2 and s[0] in ("flutter", "aerostatic")}
        add = [(kind, d) for d in failing for kind in ("flutter", "aerostatic")
               if (kind, d) not in have]
        if add and trial.N + 3 * len(failing) <= max_basis:
            shapes = shapes + add
        elif trial.N + 2 <= max_basis and m + 2 <= model.n_b:
            m += 2
        else:
            break
        try:
            basis = modal_basis(model, m, basis_dT, shapes)
        except ConvergenceError as exc:
            steps.append({"error": str(exc)})
            break
    info = dict(basis.info, requested_n_modes=int(n_modes), enrichment=steps,
                max_basis=int(max_basis))
    basis = Basis(basis.Phi, basis.n_modes, info)
    same_grid = np.array_equal(np.asarray(temps, float), grid)
    rom = trial if same_grid else _assemble(model, basis, grid, key, progress)
    if not same_grid:
        cert = certify(rom, model, temps, tolerance=tolerance, fe_results=fe_results)
    rom = dataclasses.replace(rom, key=key, basis_info=info, certificate=cert.to_dict())
    if warn:
        warn_if_failed(cert, "smahc rom")
    return rom


def _finite_or_none(x):
    return float(x) if x is not None and np.isfinite(x) else None


def reduce_model(config_or_model, n_modes: int = 12, dT_grid=None, basis_dT: float = 0.0,
                 static_shapes=(), cache=True, *, certify_dT=None,
                 tolerance: float | None = None, max_basis: int = DEFAULT_MAX_BASIS
                 ) -> ReducedModel:
    """The exact cubic ROM of a panel (formulation sec. 7), from the cache when valid.

    Parameters
    ----------
    config_or_model : PanelConfig, str, dict or PanelModel
        A configuration (anything :func:`solver.config.load_config` accepts) or a
        built FE model (its ``config`` sets the hash, so mesh overrides count).
    n_modes : int
        Number of in-vacuo modes in the basis (the requested size; the certificate's
        enrichment may add more).
    dT_grid : array_like (nT,), optional
        Temperature rises (deg C), strictly increasing (default :func:`default_dT_grid`).
    basis_dT : float
        Temperature rise of the modal analysis (deg C).
    static_shapes : sequence
        ``(dT, lambda)`` pairs and/or ``W_b`` vectors appended to the basis
        (:func:`solver.rom.basis.modal_basis`).
    cache : bool or str or Path
        True: the default cache directory (``$SMAHC_CACHE_DIR`` or ``~/.cache/smahc/rom``);
        a path: that directory; False: build without reading or writing a cache.
    certify_dT : sequence of float, optional
        Temperatures (deg C, inside the grid) at which the ROM's linear flutter
        boundaries are certified against the FE ones (:mod:`solver.rom.certificate`);
        while the certificate fails, two more in-vacuo modes are added, up to
        ``max_basis`` columns; a ROM that still fails is returned with a warning on
        stderr naming the certificate's figure. None: no certificate.
    tolerance : float, optional
        Certificate tolerance on the relative boundary difference (default 0.5 %).
    max_basis : int
        Largest basis the enrichment builds.

    Returns
    -------
    ReducedModel
    """
    from solver.config import config_hash

    from . import cache as _cache
    from .certificate import DEFAULT_TOLERANCE

    model = _as_model(config_or_model)
    grid = default_dT_grid(model.config) if dT_grid is None else _check_grid(dT_grid)
    tolerance = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    temps, tolerance, max_basis = _check_certify(certify_dT, tolerance, max_basis, grid)
    opts = basis_options(n_modes, basis_dT, static_shapes, model, temps, tolerance, max_basis)
    key = _cache.cache_key(config_hash(model.config), int(n_modes), grid, opts)

    def build():
        return build_reduced_model(model, n_modes, grid, basis_dT, static_shapes, key=key,
                                   certify_dT=temps, tolerance=tolerance, max_basis=max_basis,
                                   warn=False)

    if cache is False or cache is None:
        rom = build()
    else:
        rom = _cache.load_or_build(key, build, None if cache is True else cache)
    if rom.certificate:
        from .certificate import Certificate, warn_if_failed

        warn_if_failed(Certificate.from_dict(rom.certificate), "smahc rom")
    return rom


# ----------------------------------------------------------------------------- diagnostics
def interpolation_error(rom: ReducedModel, model=None, *, q_amplitude: float = 1.0,
                        n_q: int = 4, rng=None, points=None) -> dict:
    """Error of the linear interpolation in ``dT`` of the restoring force.

    At the mid-point of every grid interval (or at ``points``), compares
    ``r_interp(q)`` with ``r_exact(q)`` from coefficients computed exactly there, for
    ``n_q`` random ``q`` with entries uniform in ``[-q_amplitude, q_amplitude]``.

    Parameters
    ----------
    rom : ReducedModel
    model : PanelModel
        The FE model ``rom`` was reduced from (a ROM holds no configuration); required.
    q_amplitude : float
    n_q : int
    rng : numpy.random.Generator, optional
        Default ``np.random.default_rng(0)``.
    points : array_like, optional
        Temperatures to test instead of the mid-points.

    Returns
    -------
    dict
        ``max_rel_error`` (2-norm relative), ``at_dT`` (where it occurs), ``per_point``
        (array of the max relative error at each tested temperature), ``dT`` (tested).
    """
    if model is None:
        raise SmahcInputError("model", "interpolation_error needs the ROM's FE model")
    rng = np.random.default_rng(0) if rng is None else rng
    g = rom.dT_grid
    pts = 0.5 * (g[1:] + g[:-1]) if points is None else np.asarray(points, float).ravel()
    ops = reduction_operators(model, rom.basis)
    qs = rng.uniform(-q_amplitude, q_amplitude, size=(n_q, rom.N))
    per = np.empty(pts.size)
    for k, dT in enumerate(pts):
        co = coefficients_at(ops, model, float(dT))
        ex = (co.r0 + qs @ co.K1.T + np.einsum("ijk,bj,bk->bi", co.K2, qs, qs)
              + np.einsum("ijkl,bj,bk,bl->bi", co.K3, qs, qs, qs, optimize=True))
        ip = rom.force(qs, float(dT))
        per[k] = float(np.max(np.linalg.norm(ip - ex, axis=1) / np.linalg.norm(ex, axis=1)))
    k = int(np.argmax(per))
    return {"max_rel_error": float(per[k]), "at_dT": float(pts[k]), "per_point": per,
            "dT": pts}
