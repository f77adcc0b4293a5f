"""Shared fixtures: the symbolic equations of motion derived independently of the package."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from heli2dof.params import FIELDS


@functools.cache
def lagrangian_equations():
    """Euler-Lagrange equations of the 2-DOF helicopter, derived with sympy.

    Returns ``(f, symbols)`` where ``f(theta, dtheta, psi, dpsi, v_p, v_y, *params)``
    gives ``(theta'', psi'')`` and ``symbols`` the sympy objects used.
    """
    t = sp.symbols("t")
    m, l, jp, jy, kpp, kpy, kyp, kyy, bp, by, g = sp.symbols(
        "m l J_p J_y K_pp K_py K_yp K_yy B_p B_y g", real=True
    )
    vp, vy = sp.symbols("V_p V_y", real=True)
    theta, psi = sp.Function("theta")(t), sp.Function("psi")(t)
    xc = l * sp.cos(theta) * sp.cos(psi)
    yc = -l * sp.cos(theta) * sp.sin(psi)
    zc = l * sp.sin(theta)
    kinetic = (
        sp.Rational(1, 2) * jp * theta.diff(t) ** 2
        + sp.Rational(1, 2) * jy * psi.diff(t) ** 2
        + sp.Rational(1, 2) * m * (xc.diff(t) ** 2 + yc.diff(t) ** 2 + zc.diff(t) ** 2)
    )
    potential = m * g * zc
    lag = kinetic - potential
    forces = {
        theta: kpp * vp + kpy * vy - bp * theta.diff(t),
        psi: kyp * vp + kyy * vy - by * psi.diff(t),
    }
    eqs = [sp.Eq(lag.diff(q.diff(t)).diff(t) - lag.diff(q), forces[q]) for q in (theta, psi)]
    acc = sp.solve(eqs, [theta.diff(t, 2), psi.diff(t, 2)], dict=True)[0]
    th, dth, ps, dps = sp.symbols("theta dtheta psi dpsi", real=True)
    subs = {theta.diff(t): dth, psi.diff(t): dps}
    exprs = []
    for q in (theta, psi):
        e = acc[q.diff(t, 2)].subs(subs).subs({theta: th, psi: ps})
        exprs.append(sp.simplify(e))
    params = (m, l, jp, jy, kpp, kpy, kyp, kyy, bp, by, g)
    f = sp.lambdify((th, dth, ps, dps, vp, vy, *params), exprs, "numpy")
    return f, {"state": (th, dth, ps, dps), "inputs": (vp, vy), "params": params, "exprs": exprs}


def symbolic_params(p) -> tuple[float, ...]:
    """The eleven physical parameters of a PlantParams, in ``lagrangian_equations`` order."""
    names = [n for n in FIELDS if not n.startswith("v_")]
    return tuple(getattr(p, n) for n in names)


DIVERGING_YAW_TOML = """\
duration_s = 2.0
[initial]
pitch_deg = 0.0
[plant]
l_cm_m = 1e-9
g_m_s2 = 0.0
K_yy_Nm_V = 10.0
B_yaw_Nms_rad = 0.0
[controller]
pitch = "open_loop"
yaw = "open_loop"
"""
"""A base scenario whose yaw diverges (rate above 1000 rad/s) when v_yaw_V is large:
centre of mass at the pivot, no gravity, no yaw damping, a strong yaw motor."""


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


# --------------------------------------------------------------------------- a real browser


@pytest.fixture(scope="session")
def chromium(tmp_path_factory):
    """A headless Chromium driven by Playwright (:mod:`heli2dof.explore.chromium`, a
    fresh profile); the test is skipped, saying why, where there is no browser."""
    from heli2dof.explore import chromium as browser

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright for Python is not installed (pip install -e '.[test]')")
    if browser.executable() is None:
        pytest.skip(
            "no Chromium on this machine: install Debian's (apt-get install chromium; "
            ".ci/run does as root) or set HELI2DOF_CHROMIUM"
        )
    with sync_playwright() as pw:
        context = browser.launch(pw, tmp_path_factory.mktemp("chromium-profile"))
        try:
            yield context
        finally:
            context.close()
