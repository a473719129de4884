"""Shared helpers of the FE model's tests (a plain module: ``from fe_fixtures import ...``).

``tests/conftest.py`` belongs to the whole suite; the FE tests keep their own helpers here.

Contents
--------
``isotropic_config(...)``
    Configuration dict of a homogeneous isotropic aluminium-like plate or shell (one ply,
    no temperature dependence), so that the classical closed forms apply exactly:
    ``D = E h^3 / (12 (1 - nu^2))``, ``N_T = E alpha h dT / (1 - nu)``.
``long_arch_config(...)``
    The paper's clamped composite shell stretched to ``b = 1.5 m`` (``b / a ~ 3.9``): away
    from the short edges it behaves like a clamped shallow arch, which has a symmetric limit
    point under uniform pressure (Fung & Kaplan 1952, NACA TN 2840).
``cached_model(source, **overrides)``
    ``build_model`` memoised on its arguments (models are frozen; tests share them).
``fd_jacobian(model, W, dT, rel_step)``, ``fd_gradient(model, W, dT, rel_step)``
    Central finite differences of ``f`` and of the strain energy, each column's step scaled
    by ``model.dof_scale``.
``tiny_panel_toml(name, volume_fraction=0, H_over_h=0)``
    TOML text of the suite's 4 x 4 test panel (0.3 x 0.25 x 0.001 m cross-ply
    ``[0/90]s`` graphite-epoxy, bilinear membrane, 3-point Gauss): the CLI tests' panel.
``ss_aluminium_toml(name)``
    TOML text of the CLI tests' 0.3 x 0.3 x 0.001 m simply supported aluminium square
    (4 x 4, bilinear membrane, ``mu/M = 0.01``).
``loglog_slope(h, err)``
    Least-squares slope of ``log err`` against ``log h``.
``bicubic_field(coeffs, x, y)``
    A bicubic polynomial ``sum c_ij x^i y^j`` and its derivatives
    ``(p, p_x, p_y, p_xx, p_yy, p_xy)``.
"""

from __future__ import annotations

import functools
import json

import numpy as np

#: aluminium-like isotropic material (SI): E (Pa), nu, rho (kg/m^3), alpha (1/K)
E_ALU, NU_ALU, RHO_ALU, ALPHA_ALU = 71e9, 0.3, 2700.0, 22.5e-6


def tiny_panel_toml(name: str, volume_fraction: float = 0.0, H_over_h: float = 0.0) -> str:
    """TOML of the 4 x 4 test panel (module docstring), optionally with SMA or a rise."""
    sma = f"[sma]\nvolume_fraction = {volume_fraction}\n" if volume_fraction else ""
    rise = f"H_over_h = {H_over_h}\n" if H_over_h else ""
    return (f'name = "{name}"\n[panel]\na = 0.3\nb = 0.25\nh = 0.001\n{rise}'
            f'[laminate]\nlayup = [0, 90, 90, 0]\n{sma}'
            '[mesh]\nnx = 4\nny = 4\nmembrane = "bilinear"\ngauss = 3\n')


def ss_aluminium_toml(name: str) -> str:
    """TOML of the simply supported aluminium test square (module docstring)."""
    return (f'name = "{name}"\n[panel]\na = 0.3\nb = 0.3\nh = 0.001\n'
            'boundary = "simply_supported"\ninplane = "immovable"\n'
            '[laminate]\nlayup = [0]\nmaterial = "al"\n'
            '[materials.al]\nE1 = 70e9\nnu12 = 0.3\nrho = 2700\nalpha1 = 2e-5\n'
            '[mesh]\nnx = 4\nny = 4\nmembrane = "bilinear"\n[aero]\nmu_over_M = 0.01\n')


def plate_rigidity(E: float = E_ALU, h: float = 1e-3, nu: float = NU_ALU) -> float:
    """Isotropic bending stiffness ``D = E h^3 / (12 (1 - nu^2))`` (N m)."""
    return E * h**3 / (12.0 * (1.0 - nu**2))


def isotropic_config(*, a: float = 0.3, b: float = 0.3, h: float = 1e-3,
                     boundary: str = "simply_supported", inplane: str = "immovable",
                     nx: int = 8, ny: int = 8, membrane: str = "bilinear", gauss: int = 4,
                     H_over_h: float = 0.0) -> dict:
    """Configuration dict (TOML layout) of a homogeneous isotropic panel.

    Parameters
    ----------
    a, b, h : float
        Length, width, thickness (m).
    boundary, inplane, membrane : str
        As in :mod:`solver.config`.
    nx, ny, gauss : int
        Mesh and Gauss points per direction.
    H_over_h : float
        Rise of the initial shape over the thickness (0: flat).

    Returns
    -------
    dict
        Accepted by :func:`solver.config.load_config` and :func:`solver.model.build_model`.
    """
    return {
        "name": "isotropic-test-panel",
        "panel": {"a": a, "b": b, "h": h, "H_over_h": H_over_h, "boundary": boundary,
                  "inplane": inplane},
        "laminate": {"layup": [0.0], "material": "alu"},
        "materials": {"alu": {"E1": E_ALU, "nu12": NU_ALU, "rho": RHO_ALU,
                              "alpha1": ALPHA_ALU}},
        "mesh": {"nx": nx, "ny": ny, "membrane": membrane, "gauss": gauss},
    }


def long_arch_config(*, H_over_h: float = 2.0, nx: int = 4, ny: int = 4, b: float = 1.5,
                     membrane: str = "bilinear") -> dict:
    """The paper's clamped shell (``paper-shell-1`` laminate and ``a, h``) with ``b = 1.5 m``."""
    from solver.presets import preset_dict

    d = preset_dict("paper-shell-1")
    d["name"] = f"long-arch-H{H_over_h:g}"
    d["panel"]["b"] = b
    d["panel"]["H_over_h"] = H_over_h
    d["mesh"].update(nx=nx, ny=ny, membrane=membrane)
    return d


@functools.lru_cache(maxsize=64)
def _cached(key: str, nx, ny, membrane, n_gauss):
    from solver.model import build_model

    source = json.loads(key)
    return build_model(source, nx=nx, ny=ny, membrane=membrane, n_gauss=n_gauss)


def cached_model(source, *, nx: int | None = None, ny: int | None = None,
                 membrane: str | None = None, n_gauss: int | None = None):
    """``solver.model.build_model`` memoised on (source, overrides); source: preset or dict."""
    return _cached(json.dumps(source, sort_keys=True), nx, ny, membrane, n_gauss)


def fd_jacobian(model, W: np.ndarray, dT: float, rel_step: float = 1e-5) -> np.ndarray:
    """Central-difference ``d f / d W`` (dense, n x n), step ``rel_step * dof_scale[j]``."""
    from solver.model import internal_force

    n = model.n
    J = np.empty((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = rel_step * model.dof_scale[j]
        fp, _ = internal_force(model, W + d, dT, tangent=False)
        fm, _ = internal_force(model, W - d, dT, tangent=False)
        J[:, j] = (fp - fm) / (2.0 * d[j])
    return J


def fd_gradient(model, W: np.ndarray, dT: float, rel_step: float = 1e-5) -> np.ndarray:
    """Central-difference gradient of ``strain_energy`` (n,), step ``rel_step * dof_scale``."""
    from solver.model import strain_energy

    n = model.n
    g = np.empty(n)
    for j in range(n):
        d = np.zeros(n)
        d[j] = rel_step * model.dof_scale[j]
        g[j] = (strain_energy(model, W + d, dT) - strain_energy(model, W - d, dT)) / (2 * d[j])
    return g


def loglog_slope(h, err) -> float:
    """Least-squares slope of ``log(err)`` against ``log(h)``."""
    return float(np.polyfit(np.log(np.asarray(h, float)), np.log(np.asarray(err, float)), 1)[0])


def bicubic_field(c: np.ndarray, x, y) -> tuple[np.ndarray, ...]:
    """``p = sum_ij c[i, j] x^i y^j`` (``c`` shape (4, 4)) and its derivatives at ``(x, y)``.

    Returns
    -------
    p, p_x, p_y, p_xx, p_yy, p_xy : ndarray
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)

    def mono(t, k, d):  # d-th derivative of t^k
        if k < d:
            return np.zeros_like(t)
        coef = float(np.prod(np.arange(k - d + 1, k + 1))) if d else 1.0
        return coef * t ** (k - d)

    def field(dx, dy):
        out = np.zeros(np.broadcast(x, y).shape)
        for i in range(c.shape[0]):
            for j in range(c.shape[1]):
                out = out + c[i, j] * mono(x, i, dx) * mono(y, j, dy)
        return out

    return field(0, 0), field(1, 0), field(0, 1), field(2, 0), field(0, 2), field(1, 1)
