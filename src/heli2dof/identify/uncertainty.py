r"""Uncertainty of the estimates: standard errors, intervals, identifiability warnings.

The information on the parameters is the Schur complement of the Gauss-Newton
matrix (segment states eliminated, :func:`heli2dof.identify.fit.reduced_information`);
its inverse is the covariance for white residuals. :func:`uncertainty` also forms the
segment-clustered sandwich and takes the larger standard error of the two;
:func:`identifiability_warnings` names the parameters the data cannot separate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import stdtrit

CORRELATION_WARN = 0.95
"""A pair of estimates correlated beyond this (in absolute value) gets a warning."""

NULL_DIRECTION_WARN = 1e-3
"""An eigenvalue of the correlation matrix below this marks parameters the data
cannot separate (their combination along its eigenvector is nearly undetermined)."""

LOADING_NAMED = 0.2
"""Parameters with an eigenvector component above this are named in such a warning."""

RELATIVE_HALF_WIDTH_WARN = 0.25
"""A 95 % interval wider than this fraction of its estimate, either side, is a warning."""


def robust_covariance(info_inv: np.ndarray, scores: np.ndarray) -> np.ndarray:
    r"""Cluster-robust (sandwich) covariance with the segments as clusters.

    .. math:: C = \frac{S}{S-1} I^{-1} \Big(\sum_s g_s g_s^T\Big) I^{-1}

    with :math:`I` the reduced information and :math:`g_s = J_{p,s}^T r_s` the score of
    segment :math:`s` (at the optimum of its own initial state this is also the
    score with the state eliminated). Unlike :math:`I^{-1}` alone it stays honest
    when the residuals are correlated within a segment, as quantisation errors
    are when the rig moves slowly; for white residuals the two agree.
    """
    n_seg = scores.shape[0]
    middle = scores.T @ scores * (n_seg / max(n_seg - 1, 1))
    return info_inv @ middle @ info_inv


@dataclass(frozen=True)
class Uncertainty:
    """Standard errors (scaled units), correlation, and the indices the data cannot fix."""

    std_error: np.ndarray
    correlation: np.ndarray
    singular: tuple[int, ...]


SINGULAR_RATIO = 1e-10
"""An information eigenvalue below this fraction of the largest counts as zero."""


def uncertainty(info: np.ndarray, scores: np.ndarray) -> Uncertainty:
    """Standard errors: the larger of the Gauss-Newton and the cluster-robust one.

    The Gauss-Newton covariance :math:`I^{-1}` is exact for white residuals; the
    robust one (:func:`robust_covariance`) for residuals correlated within a
    segment. Taking the larger keeps the intervals honest in both cases. When
    ``info`` is singular, the parameters along its null directions are returned in
    ``singular`` and get infinite standard errors.
    """
    n = info.shape[0]
    if n == 0:
        return Uncertainty(np.zeros(0), np.zeros((0, 0)), ())
    values, vectors = np.linalg.eigh(info)
    zero = values <= SINGULAR_RATIO * max(float(np.abs(values).max()), 1e-300)
    singular = tuple(sorted({int(i) for vec in vectors.T[zero]
                             for i in np.flatnonzero(np.abs(vec) > LOADING_NAMED)}))  # fmt: skip
    inv = np.linalg.pinv(info, rcond=SINGULAR_RATIO, hermitian=True)
    var = np.maximum(np.diag(inv), np.diag(robust_covariance(inv, scores)))
    se = np.sqrt(np.maximum(var, 0.0))
    d = np.sqrt(np.maximum(np.diag(inv), 1e-300))
    corr = np.clip(inv / np.outer(d, d), -1.0, 1.0)
    np.fill_diagonal(corr, 1.0)
    se[list(singular)] = math.inf
    return Uncertainty(se, corr, singular)


def interval_quantiles(n_segments: int, n_free: int) -> tuple[float, float]:
    """Student-t factors of the 95 % intervals, each alone and all together (Bonferroni).

    The degrees of freedom are the segments less one (the robust covariance has one
    independent score per segment).
    """
    dof = max(n_segments - 1, 1)
    each = float(stdtrit(dof, 0.975))
    together = float(stdtrit(dof, 1.0 - 0.025 / max(n_free, 1)))
    return each, together


def correlated_groups(correlation: np.ndarray, threshold: float) -> list[list[int]]:
    """Groups of parameters linked by correlations beyond ``threshold`` (connected sets)."""
    n = correlation.shape[0]
    linked = np.abs(correlation) > threshold
    seen, groups = set(), []
    for i in range(n):
        if i in seen or not linked[i].sum() > 1:
            continue
        group, todo = [], [i]
        while todo:
            j = todo.pop()
            if j in seen:
                continue
            seen.add(j)
            group.append(j)
            todo += [k for k in np.flatnonzero(linked[j]) if k not in seen]
        groups.append(sorted(group))
    return groups


def identifiability_warnings(
    free: Sequence[str], correlation: np.ndarray, singular: Sequence[str]
) -> list[str]:
    """Warnings naming the parameters the data cannot separate.

    One warning for parameters along a null direction of the information matrix
    (``singular``), one per group of parameters correlated beyond
    :data:`CORRELATION_WARN`, and one per further near-null direction of the
    correlation matrix (eigenvalue below :data:`NULL_DIRECTION_WARN`) that involves
    parameters no group names yet.
    """
    out = []
    if singular:
        out.append(
            "the data do not determine " + ", ".join(singular) + " at all (the information "
            "matrix is singular): their estimates are arbitrary; fix some of them"
        )
    named: set[str] = set()
    for group in correlated_groups(correlation, CORRELATION_WARN):
        sub = np.abs(correlation[np.ix_(group, group)]) - np.eye(len(group))
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        names = [free[k] for k in group]
        named.update(names)
        out.append(
            f"{', '.join(names)} are correlated (|r| > {CORRELATION_WARN}; "
            f"{free[group[i]]} with {free[group[j]]}: r = {correlation[group[i], group[j]]:+.4f}): "
            "the data fix a combination of them far better than each one; fix one of them "
            "or excite the plant differently"
        )
    if len(free) > 2 and np.isfinite(correlation).all():
        values, vectors = np.linalg.eigh(correlation)
        for lam, vec in zip(values, vectors.T, strict=True):
            names = [free[i] for i in np.flatnonzero(np.abs(vec) > LOADING_NAMED)]
            if lam < NULL_DIRECTION_WARN and not set(names) <= named:
                named.update(names)
                out.append(
                    f"{', '.join(names)} share a direction the data hardly determine "
                    f"(correlation-matrix eigenvalue {lam:.1e})"
                )
    return out
