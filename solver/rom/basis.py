r"""The reduction basis ``Phi`` of a panel, and the FE reference states it is made of.

Contract
--------
:func:`modal_basis` returns a :class:`Basis`: the ``n_modes`` lowest in-vacuo modes of the
panel about the membrane state at ``basis_dT`` (:func:`solver.buckling.natural_modes`),
followed by static shapes (FE static states ``W_b`` at ``(dT, lambda)``, the real and
imaginary parts of the FE critical flutter mode ``("flutter", dT)``, the FE aerostatic
state at the FE damped boundary ``("aerostatic", dT)``, or given vectors), Gram-Schmidt
orthogonalised in the ``M_b`` inner product. Every column is scaled so that its
normalising nodal ``|w|`` is ``h``, with that node's ``w`` positive (:func:`_scale_to_h`,
:func:`_canonical_index`): ``q_i`` reads as an amplitude over ``h``. The FE states
(:func:`fe_boundary`, :func:`_fe_critical_state`, :func:`_fe_static_W`) are memoised per
model in the process, so that the basis and the certificate (:mod:`solver.rom.certificate`)
of one build share them. The reduction on the basis is :mod:`solver.rom.coefficients`, the
builder :mod:`solver.rom.reduce`.

Why a module of its own: the basis is the one choice of the ROM (the condensation and the
coefficients are exact for any basis); it depends on the FE solvers only, and the
certificate needs its FE reference states without depending on the builder (which calls
the certificate).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from solver.errors import ConvergenceError, SmahcInputError

__all__ = ["Basis", "fe_boundary", "modal_basis"]


@dataclass(frozen=True)
class Basis:
    """Reduction basis ``Phi`` and where it came from.

    Attributes
    ----------
    Phi : ndarray, shape (n_b, N)
        Columns scaled to max nodal ``|w| = h`` (largest-magnitude node positive).
    n_modes : int
        The first ``n_modes`` columns are in-vacuo modes.
    info : dict
        See :attr:`ReducedModel.basis_info`.
    """

    Phi: np.ndarray
    n_modes: int
    info: dict


def _membrane_state(model, dT: float) -> np.ndarray:
    """Free vector with ``W_b = 0`` and ``f_m = 0`` solved at ``dT`` (exact: linear in W_m)."""
    from solver.buckling import prebuckling_state

    return prebuckling_state(model, dT)


def _nodal_w(model, Wb: np.ndarray) -> np.ndarray:
    return model.nodal_deflection(np.concatenate([Wb, np.zeros(model.n_m)]))


def _canonical_index(x: np.ndarray) -> int:
    """First index whose magnitude is within 1e-6 of the largest: the normalising entry.

    The plain argmax is not canonical: antisymmetric modes have extremes of equal
    magnitude and opposite sign, and round-off (BLAS threads, library version) decides
    between them; the first of the near-maximal entries does not depend on it.
    """
    a = np.abs(x)
    return int(np.flatnonzero(a >= (1.0 - 1e-6) * a.max())[0])


def _scale_to_h(model, v: np.ndarray) -> np.ndarray:
    """``v`` scaled so that its normalising nodal deflection is ``+h`` (sign canonical).

    On a coarse mesh a mode can vanish at every node (``sin(4 pi x / a)`` on 4
    elements): its nodal maximum is then round-off and scaling it to ``h`` blows it up
    (``Mq`` condition 1e26 measured). When the nodal maximum is below 0.1 of the rms
    deflection ``sqrt(v' M_b v / (rho_h a b))`` (a sampled sine gives >= 1.4), the rms is
    scaled to ``h`` instead, the sign still set by the largest nodal entry.
    """
    w = _nodal_w(model, v).ravel()
    k = _canonical_index(w)
    rms = float(np.sqrt(max(v @ (model.M_b @ v), 0.0) / (model.rho_h * model.a * model.b)))
    if abs(w[k]) < 0.1 * rms:
        return v * (model.h / rms) * (1.0 if w[k] >= 0 else -1.0)
    if w[k] == 0.0:
        raise ValueError("basis vector with zero nodal deflection")
    return v * (model.h / w[k])


def _static_shape_specs(static_shapes, n_b: int, n: int) -> list[tuple[dict, object]]:
    """Parse ``static_shapes``: ``(descriptor (JSON-able), payload)`` per entry."""
    out = []
    if static_shapes is None:
        return out
    for k, s in enumerate(static_shapes):
        if isinstance(s, np.ndarray) and s.ndim == 1:
            arr = np.asarray(s, dtype=float)
            if arr.shape not in ((n_b,), (n,)):
                raise SmahcInputError(f"static_shapes[{k}]", f"a vector must have shape ({n_b},) "
                                      f"(W_b) or ({n},) (W), got {arr.shape}")
            arr = np.ascontiguousarray(arr[:n_b])
            if not np.all(np.isfinite(arr)) or not np.any(arr):
                raise SmahcInputError(f"static_shapes[{k}]", "must be finite and nonzero")
            out.append(({"vector_sha256": hashlib.sha256(arr.tobytes()).hexdigest()}, arr))
            continue
        if isinstance(s, tuple | list) and len(s) == 2 and s[0] in ("flutter", "aerostatic"):
            try:
                dT = float(s[1])
            except (TypeError, ValueError):
                dT = float("nan")
            if not np.isfinite(dT):
                raise SmahcInputError(f"static_shapes[{k}]", f"('{s[0]}', dT) needs a finite dT")
            out.append(({f"{s[0]}_dT": dT}, (s[0], dT)))
            continue
        try:
            dT, lam = (float(x) for x in s)
        except (TypeError, ValueError):
            raise SmahcInputError(f"static_shapes[{k}]", "expected a (dT, lambda) pair, "
                                  "('flutter', dT) or a W_b vector, "
                                  f"got {s!r}") from None
        if not (np.isfinite(dT) and np.isfinite(lam)):
            raise SmahcInputError(f"static_shapes[{k}]", "dT and lambda must be finite")
        out.append(({"dT": dT, "lam": lam}, (dT, lam)))
    return out


def _fe_static_Wb(model, dT: float, lam: float, what: str) -> np.ndarray:
    """FE static ``W_b`` at ``(dT, lam)`` by continuation from ``dT = 0`` (steps <= 5 C, 50)."""
    from solver.static import static_path

    n = max(1, int(np.ceil(abs(dT) / 5.0)))
    path = static_path(model, np.linspace(0.0, dT, n + 1), "dT")
    st = path.states[-1]
    if st.converged and lam != 0.0:
        n_l = max(1, int(np.ceil(abs(lam) / 50.0)))
        st = static_path(model, np.linspace(0.0, lam, n_l + 1), "lam", dT=dT, W0=st.W,
                         seed=False).states[-1]
    if not st.converged:
        raise ConvergenceError(f"{what}: FE static state at dT = {dT:g} C, lambda = {lam:g}",
                               f"did not converge (status {st.status})",
                               {"status": st.status, "iterations": st.iterations})
    return np.array(st.W[: model.n_b])


def _fe_flutter_shapes(model, dT: float, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of the FE critical flutter eigenvector at ``dT``.

    The damped frequency-domain boundary ``lambda_cr`` at ``dT`` is found with
    :func:`solver.flutter.flutter_boundary`; at ``W_s(dT, lambda_cr)`` the eigenvector
    of the least stable of the lowest eigenvalues is the flutter mode. A basis of
    in-vacuo modes converges slowly to the flutter boundary (the Ritz approximation of
    the merging pair is poor: N = 12 lowest modes of paper-plate give -1.3 %, N = 24
    +0.2 %); these two shapes make the ROM's boundary at ``dT`` exact in the limit and
    within ~0.3 % for any N >= 8 (measured on paper-plate and paper-shell-1).
    """
    from solver.flutter import aeroelastic_eigs, growth_rates

    lam, W = _fe_critical_state(model, dT, what)
    k, phi = aeroelastic_eigs(model, W, dT, lam, vectors=True)
    n = min(len(k), 8)
    re, _ = growth_rates(k[:n], float(np.sqrt(lam * model.config.aero.C_a)))
    i = int(np.argmax(re + 1e-9 * np.abs(k[:n].imag)))
    v = phi[:, i]
    if k[i].imag < 0:  # of the conjugate pair, the member with Im k > 0 (canonical)
        v = v.conj()
    v = v / v[_canonical_index(v)]  # fix the complex phase: the largest entry real
    return np.ascontiguousarray(v.real), np.ascontiguousarray(v.imag)


_FE_CRITICAL: dict = {}
_FE_BOUNDARY: dict = {}


def fe_boundary(model, dT: float):
    """:func:`solver.flutter.flutter_boundary` (damped criterion, defaults) at ``dT``,
    memoised per model in the process (basis shapes and certificate share it)."""
    from solver.flutter import flutter_boundary

    key = (id(model), float(dT))
    hit = _FE_BOUNDARY.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    fr = flutter_boundary(model, float(dT), criterion="damped")
    if len(_FE_BOUNDARY) > 64:
        _FE_BOUNDARY.clear()
    _FE_BOUNDARY[key] = (model, fr)
    return fr


def _fe_critical_state(model, dT: float, what: str) -> tuple[float, np.ndarray]:
    """FE damped boundary ``lambda_cr`` at ``dT`` and the FE static state ``W_s`` there.

    At a fold (status ``fold``) the state at ``lambda_static_limit``, the stable end of
    the fold's bracket (within the FE ``tol`` below the limit point).

    Memoised per model and ``dT`` in the process (the flutter and aerostatic shapes and
    the certificate of one build share it).
    """
    key = (id(model), float(dT))
    hit = _FE_CRITICAL.get(key)
    if hit is not None and hit[0] is model:
        return hit[1], hit[2]
    fr = fe_boundary(model, dT)
    lam = fr.lambda_cr_damped if np.isfinite(fr.lambda_cr_damped) else fr.lambda_cr
    if fr.status == "fold" and np.isfinite(fr.lambda_static_limit):
        # no static state exists past a limit point and Newton is singular at it: the
        # shapes are taken at the last converged state of the bracket (within tol of it)
        lam = float(fr.lambda_static_limit)
    if not np.isfinite(lam):
        raise ConvergenceError(f"{what}: flutter shapes at dT = {dT:g} C",
                               f"no flutter boundary there (status {fr.status})",
                               {"status": fr.status})
    W = _fe_static_W(model, dT, lam, what)
    if len(_FE_CRITICAL) > 64:
        _FE_CRITICAL.clear()
    _FE_CRITICAL[key] = (model, float(lam), W)
    return float(lam), W


def _fe_static_W(model, dT: float, lam: float, what: str) -> np.ndarray:
    from solver.static import static_path

    n = max(1, int(np.ceil(abs(dT) / 5.0)))
    st = static_path(model, np.linspace(0.0, dT, n + 1), "dT").states[-1]
    if st.converged and lam != 0.0:
        n_l = max(1, int(np.ceil(abs(lam) / 50.0)))
        st = static_path(model, np.linspace(0.0, lam, n_l + 1), "lam", dT=dT, W0=st.W,
                         seed=False).states[-1]
    if not st.converged:
        raise ConvergenceError(f"{what}: FE static state at dT = {dT:g} C, lambda = {lam:g}",
                               f"did not converge (status {st.status})",
                               {"status": st.status})
    return np.array(st.W)


def modal_basis(model, n_modes: int = 12, basis_dT: float = 0.0, static_shapes=()) -> Basis:
    """In-vacuo modes about the membrane state at ``basis_dT``, plus static shapes.

    Parameters
    ----------
    model : PanelModel
    n_modes : int
        Number of lowest modes, ``1 <= n_modes <= n_b``.
    basis_dT : float
        Temperature rise (deg C) of the modal analysis (``W_b = 0``, ``f_m = 0``).
    static_shapes : sequence
        Each a ``(dT, lambda)`` pair (the FE static ``W_b`` there, by continuation from
        ``dT = 0`` with the postbuckled seed), a ``("flutter", dT)`` pair (the real and
        imaginary parts of the FE critical flutter mode at ``dT``: see
        :func:`_fe_flutter_shapes`), an ``("aerostatic", dT)`` pair (the FE static
        ``W_b`` at ``(dT, lambda_cr(dT))``, the aerostatic deflection at the FE damped
        boundary: without it a curved or heated panel's ROM boundary is 0.2-0.9 % high,
        with it within 1e-4 on the validation family, see ``docs/rom-basis.md``), or a
        vector ``W_b`` (n_b,) / ``W`` (n,).
        Orthogonalised (twice, modified Gram-Schmidt) in the ``M_b`` inner product
        against the previous columns; a shape whose remainder is below 1e-8 of its
        ``M_b`` norm is dropped and listed in ``info["dropped"]``.

    Returns
    -------
    Basis
    """
    from solver.buckling import natural_modes

    try:
        n_modes = int(n_modes)
    except (TypeError, ValueError):
        raise SmahcInputError("n_modes", f"must be an integer (got {n_modes!r})") from None
    if not 1 <= n_modes <= model.n_b:
        raise SmahcInputError("n_modes", f"must be in [1, n_b = {model.n_b}] (got {n_modes})")
    basis_dT = float(basis_dT)
    if not np.isfinite(basis_dT):
        raise SmahcInputError("basis_dT", "must be finite")
    specs = _static_shape_specs(static_shapes, model.n_b, model.n)
    W0 = _membrane_state(model, basis_dT)
    mr = natural_modes(model, basis_dT, W0, n_modes)
    cols = [_scale_to_h(model, mr.shapes[:, i]) for i in range(n_modes)]
    M = model.M_b
    kept, dropped = [], []
    vectors = []
    for k, (desc, payload) in enumerate(specs):
        if isinstance(payload, np.ndarray):
            vectors.append((desc, payload))
        elif payload[0] == "flutter":
            re, im = _fe_flutter_shapes(model, payload[1], f"static_shapes[{k}]")
            # each part is tested against the complex vector's norm: at a coalescence
            # with mu/M = 0 the imaginary part can be round-off, which its own norm
            # would not reveal
            ref = float(np.sqrt(re @ (M @ re) + im @ (M @ im)))
            vectors += [({**desc, "part": "real"}, re, ref), ({**desc, "part": "imag"}, im, ref)]
        elif payload[0] == "aerostatic":
            lam, W = _fe_critical_state(model, payload[1], f"static_shapes[{k}]")
            vectors.append(({**desc, "lam": lam}, np.array(W[: model.n_b])))
        else:
            vectors.append((desc, _fe_static_Wb(model, payload[0], payload[1],
                                                f"static_shapes[{k}]")))
    for entry in vectors:
        desc, v = entry[0], np.array(entry[1], dtype=float)
        norm0 = np.sqrt(v @ (M @ v))
        ref = entry[2] if len(entry) > 2 else norm0
        for _ in range(2):
            for c in cols:
                v = v - ((c @ (M @ v)) / (c @ (M @ c))) * c
        if norm0 == 0.0 or np.sqrt(v @ (M @ v)) <= 1e-8 * max(norm0, ref) or (
                len(entry) > 2 and np.sqrt(v @ (M @ v)) <= 1e-6 * ref):
            dropped.append(desc)
            continue
        cols.append(_scale_to_h(model, v))
        kept.append(desc)
    Phi = np.ascontiguousarray(np.column_stack(cols))
    info = {
        "kind": "modes+static" if kept else "modes",
        "dT_basis": basis_dT,
        "n_modes": n_modes,
        "omega_nondim": [None if not np.isfinite(x) else float(x) for x in mr.omega_nondim],
        "static_shapes": kept,
        "dropped": dropped,
        "mesh": {"nx": model.mesh.nx, "ny": model.mesh.ny, "membrane": model.membrane},
    }
    return Basis(Phi, n_modes, info)
