"""The large-scale constitutive relation measured on solutions (numpy only; no PETSc, no MPI).

``docs/constitutive.md`` derives, for the model linearised about a uniform state P̄, that far from
loads and boundaries the stress perturbation is a function of the chain current and its gradient,

    σ_ab − σ̄_ab = K_abc J_c + L_abcd ∂_c J_d,      J = Σ_k n_k (P_k − P̄_k),

with K = 0 and L = A[B ∇·J δ + sym ∇J] (A = −1/8, B = 7/2) for the isotropic state.  This module
measures J, ∇J and σ − σ̄ on the lattice of an output file and fits the relation in windows:

* :func:`lattice_gradient`: ∇ of node fields on the triangular lattice from each node's six
  neighbours, ``∇f ≈ (1/3h) Σ_k n_k f(r + h n_k)`` (the least-squares plane; error
  ``(h²/8) ∇Δf + O(h⁴)``), or with ``order=4`` its Richardson combination with the stencil of
  spacing 2h, ``(4 G_h − G_2h)/3``.  NaN where a neighbour is missing (surface, bottom, open
  sides, inactive nodes).
* :func:`fields`: J, ∇J, σ − σ̄ and the total current N P of a file.
* :func:`square_windows`, :func:`distance_bins`: node sets, clear of the loads and the walls.
* :func:`fit_general`: the 18 constants of K (2, 2, 2) and L (2, 2, 2, 2), symmetric in (a, b);
  :func:`fit_isotropic`: the two Lamé constants of the paper's form (K = 0), optionally with a
  free coefficient of a given zeroth-order stress.
* :func:`check`: every window's fits beside the derived constants (``largescale.expansion``),
  and for a nonlinear solution beside the local uniform state U(J) (the uniform state with the
  local current, ``uniform_state_with_current``): its stress σ⁰(U(J)) and its moduli.
* :func:`constitutive_figure`, :func:`print_table`, :func:`summary`: what ``fcm-post
  --constitutive`` writes.

Residuals are relative, ``‖σ − fit‖ / ‖σ − σ̄‖`` over the window's nodes, with the tensor norm
``|s|² = s_xx² + 2 s_xz² + s_zz²``.  Index conventions of ``fcm_petsc.largescale.expansion``:
``gradJ[..., c, d] = ∂_c J_d``, component 0 is x, 1 is z (the depth).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fcm_petsc.largescale import constants as lsc
from fcm_petsc.largescale import expansion as lsx
from fcm_petsc.physics.model import DIRECTIONS

from .output_file import OutputFile

#: (dj, di(j even), di(j odd)) of the neighbour r + h n_k, k = 0..5.
_NEIGHBOURS = ((0, 1, 1), (-1, 0, 1), (-1, -1, 0), (0, -1, -1), (1, -1, 0), (1, 0, 1))
#: stress components (a, b) fitted: xx, xz, zz; the tensor norm counts xz twice.
_COMPONENTS = ((0, 0), (0, 1), (1, 1))
_NORM_WEIGHT = np.array([1.0, 2.0, 1.0])
#: the derived constants of the isotropic state (docs/constitutive.md §2)
ISOTROPIC_A, ISOTROPIC_B = -1.0 / 8.0, 7.0 / 2.0


# ---------------------------------------------------------------------------------------------
# the gradient on the triangular lattice
# ---------------------------------------------------------------------------------------------
def _shift(f: np.ndarray, dj: int, di_even: int, di_odd: int, periodic: bool) -> np.ndarray:
    """``g[j, i] = f[j + dj, i + di(j)]`` (NaN where that node does not exist)."""
    nz, nx = f.shape[:2]
    out = np.full(f.shape, np.nan)
    j = np.arange(nz)
    src_j = j + dj
    ok_j = (src_j >= 0) & (src_j < nz)
    for parity, di in ((0, di_even), (1, di_odd)):
        rows = j[ok_j & (j % 2 == parity)]
        if rows.size == 0:
            continue
        i = np.arange(nx) + di
        if periodic:
            i = i % nx
            out[rows] = f[rows + dj][:, i]
        else:
            ok_i = (i >= 0) & (i < nx)
            out[rows[:, None], np.arange(nx)[ok_i][None, :]] = f[rows + dj][:, i[ok_i]]
    return out


def _neighbour(f: np.ndarray, k: int, steps: int, periodic: bool) -> np.ndarray:
    """f at ``r + steps·h n_k`` (steps = 1 or 2)."""
    dj, de, do = _NEIGHBOURS[k]
    if steps == 1:
        return _shift(f, dj, de, do, periodic)
    if steps == 2:  # two rows down/up keep the parity: the x shift is de + do
        return _shift(f, 2 * dj, de + do, de + do, periodic)
    raise ValueError("steps must be 1 or 2")


def lattice_gradient(f: np.ndarray, spacing: float, periodic: bool = False,
                     order: int = 2) -> np.ndarray:
    """Gradient of node values ``f`` (nz, nx, ...) on the triangular lattice: (nz, nx, 2, ...).

    ``order=2``: the least-squares plane through the six neighbours, ``(1/3h) Σ_k n_k f(r + h n_k)``
    (Σ_k n_k n_k = 3 I, and the odd moments of the six directions vanish, so the error is
    ``(h²/8) ∇Δf + O(h⁴)``).  ``order=4``: ``(4 G_h − G_2h)/3``, removing that term.  NaN where a
    neighbour needed is missing or NaN.  ``periodic``: x-periodic with period ``nx·h``.
    """
    f = np.asarray(f, dtype=float)
    if order not in (2, 4):
        raise ValueError("order must be 2 or 4")

    def stencil(steps: int) -> np.ndarray:
        g = np.zeros(f.shape[:2] + (2,) + f.shape[2:])
        for k in range(6):
            nb = _neighbour(f, k, steps, periodic)
            for c in range(2):
                g[:, :, c] += DIRECTIONS[k, c] * nb
        return g / (3.0 * steps * spacing)

    g1 = stencil(1)
    return g1 if order == 2 else (4.0 * g1 - stencil(2)) / 3.0


# ---------------------------------------------------------------------------------------------
# the fields of a file
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fields:
    """J, ∇J and σ − σ̄ on the nodes of one solution (arrays indexed [j, i]).

    ``J`` (nz, nx, 2) = N (P − P̄), the current of the perturbation; ``J_total`` = N P (equal to
    J for the isotropic background, whose current is zero); ``gradJ`` (nz, nx, 2, 2) = ∂_c J_d;
    ``sigma`` (nz, nx, 2, 2) = σ − σ̄; ``P`` the densities.  ``valid``: nodes with finite values
    and a gradient.
    """
    x: np.ndarray
    z: np.ndarray
    P: np.ndarray
    J: np.ndarray
    J_total: np.ndarray
    gradJ: np.ndarray
    sigma: np.ndarray
    background: np.ndarray
    spacing: float
    periodic: bool
    period: float
    bottom: float
    right: float
    loads_x: tuple[float, ...]
    linearized: bool
    gradient_order: int

    @property
    def valid(self) -> np.ndarray:
        return (np.all(np.isfinite(self.gradJ), axis=(-1, -2))
                & np.all(np.isfinite(self.sigma), axis=(-1, -2)))

    def load_distance(self) -> np.ndarray:
        """Distance (λ) of every node from the nearest load point (x0, 0); periodic images."""
        if not self.loads_x:
            return np.full(self.x.shape, np.inf)
        d = np.full(self.x.shape, np.inf)
        for x0 in self.loads_x:
            dx = self.x - x0
            if self.periodic:
                dx = (dx + 0.5 * self.period) % self.period - 0.5 * self.period
            d = np.minimum(d, np.hypot(dx, self.z))
        return d

    def wall_distance(self) -> np.ndarray:
        """Distance (λ) of every node from the bottom and, with open sides, from the sides."""
        d = self.bottom - self.z
        if not self.periodic:
            d = np.minimum(d, np.minimum(self.x, self.right - self.x))
        return d


def fields(out: OutputFile, gradient_order: int = 2) -> Fields:
    """The fields of ``out``: J = N (P − P̄), N P, ∂J (``lattice_gradient`` of that order) and
    σ − σ̄ = T (P − P̄) (the stored stress minus the background's, recomputed from P)."""
    p = out.P - out.background
    J = np.einsum("ck,jik->jic", lsx.N_MATRIX, p)
    J_total = np.einsum("ck,jik->jic", lsx.N_MATRIX, out.P)
    sigma = np.einsum("abk,jik->jiab", lsx.DYADS, p)
    gradJ = lattice_gradient(J, out.spacing, out.periodic, gradient_order)
    domain = out.scene["domain"]
    right = out.period if out.periodic else float(domain.get("width", (out.nx - 1) * out.spacing))
    return Fields(x=out.x, z=out.z, P=out.P, J=J, J_total=J_total, gradJ=gradJ, sigma=sigma,
                  background=out.background.copy(), spacing=out.spacing, periodic=out.periodic,
                  period=out.period, bottom=out.bottom, right=right,
                  loads_x=tuple(ld.x for ld in out.loads),
                  linearized=bool(out.scene["model"].get("linearize", False)),
                  gradient_order=gradient_order)


# ---------------------------------------------------------------------------------------------
# windows
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Window:
    """A set of nodes (``mask`` over the lattice) and where it lies."""
    mask: np.ndarray
    label: str
    x: float            # mean position of its nodes
    z: float
    distance: float     # mean distance of its nodes from the load
    distance_range: tuple[float, float]

    @property
    def nodes(self) -> int:
        return int(self.mask.sum())


def _window(f: Fields, mask: np.ndarray, label: str, dist: np.ndarray) -> Window:
    d = dist[mask]
    return Window(mask=mask, label=label, x=float(f.x[mask].mean()), z=float(f.z[mask].mean()),
                  distance=float(d.mean()), distance_range=(float(d.min()), float(d.max())))


def usable(f: Fields, load_margin: float, wall_margin: float) -> np.ndarray:
    """Nodes with a gradient, at least ``load_margin`` from every load and ``wall_margin`` from
    the bottom and (open sides) the sides."""
    return f.valid & (f.load_distance() >= load_margin) & (f.wall_distance() >= wall_margin)


def square_windows(f: Fields, size: float, *, load_margin: float = 4.0, wall_margin: float = 4.0,
                   min_fill: float = 0.5) -> list[Window]:
    """Squares of side ``size`` tiling the domain (the first load at a column centre), keeping
    the usable nodes (:func:`usable`); a square keeps when at least ``min_fill`` of its nodes
    are usable."""
    keep = usable(f, load_margin, wall_margin)
    dist = f.load_distance()
    x0 = f.loads_x[0] if f.loads_x else 0.5 * f.right
    col = np.floor((f.x - x0) / size + 0.5).astype(int)
    row = np.floor(f.z / size).astype(int)
    windows = []
    for r in range(row.min(), row.max() + 1):
        for c in range(col.min(), col.max() + 1):
            square = (row == r) & (col == c)
            mask = square & keep
            if square.sum() and mask.sum() >= max(min_fill * square.sum(), 3):
                windows.append(_window(f, mask, f"sq[{r},{c}]", dist))
    return windows


def distance_bins(f: Fields, edges: Sequence[float], *, wall_margin: float = 4.0,
                  min_nodes: int = 12) -> list[Window]:
    """Annuli ``edges[n] ≤ r < edges[n+1]`` about the loads (r: distance from the nearest load),
    keeping the usable nodes; empty or tiny annuli are left out."""
    keep = usable(f, 0.0, wall_margin)
    dist = f.load_distance()
    windows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mask = keep & (dist >= lo) & (dist < hi)
        if mask.sum() >= min_nodes:
            windows.append(_window(f, mask, f"r[{lo:g},{hi:g})", dist))
    return windows


def wall_bins(f: Fields, edges: Sequence[float], *, load_margin: float = 16.0,
              min_nodes: int = 12) -> list[Window]:
    """Nodes at least ``load_margin`` from the loads, binned by their distance from the bottom
    and (open sides) the sides, ``edges[n] ≤ d < edges[n+1]``: where the walls' boundary
    layers are."""
    keep = usable(f, load_margin, 0.0)
    wall = f.wall_distance()
    dist = f.load_distance()
    windows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mask = keep & (wall >= lo) & (wall < hi)
        if mask.sum() >= min_nodes:
            windows.append(_window(f, mask, f"wall[{lo:g},{hi:g})", dist))
    return windows


def geometric_edges(start: float, stop: float, per_doubling: int = 2) -> list[float]:
    """Bin edges from ``start`` up to ``stop``, ``per_doubling`` per factor 2."""
    n = int(math.floor(per_doubling * math.log2(stop / start) + 1e-9))
    return [start * 2.0 ** (m / per_doubling) for m in range(n + 1)]


# ---------------------------------------------------------------------------------------------
# fits
# ---------------------------------------------------------------------------------------------
def tensor_norm(s: np.ndarray) -> float:
    """``sqrt(Σ_nodes Σ_ab s_ab²)`` of (..., 2, 2) symmetric tensors."""
    return float(np.sqrt(np.nansum(s * s)))


def relative_residual(sigma: np.ndarray, model: np.ndarray) -> float:
    return tensor_norm(sigma - model) / tensor_norm(sigma)


@dataclass(frozen=True)
class GeneralFit:
    """``σ_ab = K_abc J_c + L_abcd ∂_c J_d`` fitted by least squares (6 + 12 unknowns)."""
    K: np.ndarray
    L: np.ndarray
    residual: float
    #: condition number of the design matrix with unit columns: the fit resolves all 18
    #: constants only where it is moderate (see docs/constitutive-check.md)
    condition: float


@dataclass(frozen=True)
class IsotropicFit:
    """``σ = λ_L ∇·J δ + 2 μ_L sym∇J (+ c σ_extra)``: A = 2μ_L, B = λ_L/A, ν = B/(1 + 2B)."""
    lame_lambda: float
    lame_mu: float
    residual: float
    extra: float = float("nan")
    #: least-squares standard error of ν (as if the misfit were noise: an indicator of how well
    #: the window's gradients separate λ_L from μ_L, e.g. large where ∇·J ≈ 0)
    nu_error: float = float("nan")

    @property
    def A(self) -> float:
        return 2.0 * self.lame_mu

    @property
    def B(self) -> float:
        return self.lame_lambda / self.A

    @property
    def nu(self) -> float:
        return self.B / (1.0 + 2.0 * self.B)

    @property
    def E(self) -> float:
        return self.A * (1.0 + self.nu)


def fit_general(J: np.ndarray, gradJ: np.ndarray, sigma: np.ndarray,
                with_K: bool = True) -> GeneralFit:
    """Least-squares K, L from nodes: J (n, 2), gradJ (n, 2, 2), sigma (n, 2, 2).

    Each of σ_xx, σ_xz, σ_zz is fitted on its own against the six regressors (J_x, J_z, ∂_xJ_x,
    ∂_xJ_z, ∂_zJ_x, ∂_zJ_z), so K and L are symmetric in (a, b) by construction.  ``with_K``
    False fits L alone (K = 0).
    """
    cols = [gradJ.reshape(-1, 4)]
    if with_K:
        cols.insert(0, J.reshape(-1, 2))
    X = np.concatenate(cols, axis=1)
    scale = np.linalg.norm(X, axis=0)
    scale[scale == 0] = 1.0
    Xs = X / scale
    Y = np.stack([sigma[:, a, b] for a, b in _COMPONENTS], axis=1)
    coef, *_ = np.linalg.lstsq(Xs, Y, rcond=None)
    coef = coef / scale[:, None]
    K = np.zeros((2, 2, 2))
    L = np.zeros((2, 2, 2, 2))
    for m, (a, b) in enumerate(_COMPONENTS):
        kab = coef[:2, m] if with_K else np.zeros(2)
        lab = coef[2 if with_K else 0:, m].reshape(2, 2)
        K[a, b] = K[b, a] = kab
        L[a, b] = L[b, a] = lab
    fit = np.einsum("abc,nc->nab", K, J) + np.einsum("abcd,ncd->nab", L, gradJ)
    return GeneralFit(K=K, L=L, residual=relative_residual(sigma, fit),
                      condition=float(np.linalg.cond(Xs)))


def gauge_free(dL: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The part of a change ``dL`` of L that solutions can see when K ≠ 0.

    On solutions ``∂_a σ_ab = 0`` makes ``Σ_cd K_ced ∂_c J_d = −∂_a(L_aecd ∂_c J_d)`` second
    order, so ``L_abcd → L_abcd + Σ_e C_ab,e K_ced`` (any C) changes σ only at second order: the
    fit cannot fix those 6 of the 12 constants (the projector freedom of docs/constitutive.md
    §1).  Returns dL minus its least-squares component along them, for each (a, b)."""
    G = np.stack([K[:, e, :].reshape(4) for e in range(2)], axis=1)  # (4, 2)
    out = np.array(dL, dtype=float)
    if np.linalg.norm(K) < 1e-12:
        return out
    for a, b in _COMPONENTS:
        v = dL[a, b].reshape(4)
        coef, *_ = np.linalg.lstsq(G, v, rcond=None)
        out[a, b] = out[b, a] = (v - G @ coef).reshape(2, 2)
    return out


def isotropic_stress(gradJ: np.ndarray, lame_lambda: float, lame_mu: float) -> np.ndarray:
    """``λ ∇·J δ + μ (∂_a J_b + ∂_b J_a)`` (..., 2, 2)."""
    div = gradJ[..., 0, 0] + gradJ[..., 1, 1]
    sym = gradJ + np.swapaxes(gradJ, -1, -2)
    return lame_lambda * div[..., None, None] * np.eye(2) + lame_mu * sym


def fit_isotropic(gradJ: np.ndarray, sigma: np.ndarray,
                  extra: np.ndarray | None = None) -> IsotropicFit:
    """Least-squares Lamé constants of ``σ = λ ∇·J δ + 2μ sym∇J`` (+ ``c·extra``, a given
    tensor field with a free coefficient c), in the tensor norm: gradJ, sigma, extra (n, 2, 2)."""
    basis = [isotropic_stress(gradJ, 1.0, 0.0), isotropic_stress(gradJ, 0.0, 1.0)]
    if extra is not None:
        basis.append(extra)
    X = np.stack([b.reshape(-1) for b in basis], axis=1)
    y = sigma.reshape(-1)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    fit = (X @ coef).reshape(sigma.shape)
    lam, mu = float(coef[0]), float(coef[1])
    dof = max(y.size - X.shape[1], 1)
    cov = float(np.sum((y - X @ coef) ** 2)) / dof * np.linalg.pinv(X.T @ X)
    grad = np.zeros(X.shape[1])
    grad[:2] = [mu, -lam]
    grad /= 2.0 * (lam + mu) ** 2                       # ν = λ/(2(λ + μ))
    return IsotropicFit(lame_lambda=lam, lame_mu=mu, residual=relative_residual(sigma, fit),
                        extra=float(coef[2]) if extra is not None else float("nan"),
                        nu_error=float(np.sqrt(max(grad @ cov @ grad, 0.0))))


# ---------------------------------------------------------------------------------------------
# the local uniform state of a nonlinear solution
# ---------------------------------------------------------------------------------------------
def uniform_states(J: np.ndarray, merge_weight: float = 1.0, steps: int = 8) -> np.ndarray:
    """``U(J)`` (..., 6) for whole arrays of currents; where Newton from the isotropic state's
    tangent fails, continues along t·J, t = 1/steps .. 1."""
    try:
        return lsx.uniform_state_with_current(J, merge_weight)
    except RuntimeError:
        U = None
        for t in np.linspace(1.0 / steps, 1.0, steps):
            U = lsx.uniform_state_with_current(t * J, merge_weight, start=U)
        return U


def batched_expansion(U: np.ndarray, merge_weight: float = 1.0) -> tuple[np.ndarray, ...]:
    """``(V0, V1, L)`` of the expansion about each uniform state of ``U`` (..., 6): the formulas
    of ``largescale.expansion.expansion`` over whole arrays (no checks): V0 (..., 6, 2), V1
    (..., 2, 6, 2) with ``V1[..., c, :, d]`` the fast densities per ∂_c J_d, L (..., 2, 2, 2, 2)."""
    U = np.asarray(U, dtype=float)
    M = model_jacobian(U, merge_weight)
    vt = np.linalg.svd(M)[2]
    R = np.swapaxes(vt[..., 4:, :], -1, -2)                       # (..., 6, 2): ker M
    V0 = R @ np.linalg.inv(lsx.N_MATRIX @ R)
    Z = lsx._KER_N
    X = Z @ np.linalg.inv(Z.T @ M @ Z) @ Z.T
    Pi = np.eye(6) - V0 @ lsx.N_MATRIX
    V1 = np.stack([X @ Pi @ (DIRECTIONS[:, c][:, None] * V0) for c in range(2)], axis=-3)
    return V0, V1, np.einsum("abk,...ckd->...abcd", lsx.DYADS, V1)


def gradient_moduli(U: np.ndarray, merge_weight: float = 1.0) -> np.ndarray:
    """L (..., 2, 2, 2, 2) of the expansion about each uniform state of ``U`` (..., 6)."""
    return batched_expansion(U, merge_weight)[2]


def model_jacobian(U: np.ndarray, merge_weight: float = 1.0) -> np.ndarray:
    """dS/dP (..., 6, 6) of the model with merging."""
    from fcm_petsc.physics.model import source_jacobian
    return source_jacobian(U, merge_weight, True)


def uniform_stress(J: np.ndarray, merge_weight: float = 1.0) -> np.ndarray:
    """σ⁰(U(J)) (..., 2, 2): the stress of the uniform state with current J."""
    return np.einsum("abk,...k->...ab", lsx.DYADS, uniform_states(J, merge_weight))


def uniform_state_with_stress(sigma: np.ndarray, J0: np.ndarray, sigma_bg: np.ndarray,
                              merge_weight: float = 1.0, steps: int = 20) -> tuple[np.ndarray, float]:
    """The current J_σ of the uniform state whose stress is nearest to ``sigma`` (2, 2, a
    perturbation about ``sigma_bg``): Gauss–Newton on the 3 components for the 2 unknowns from
    ``J0`` (central differences, all five states in one whole-array solve).  Returns
    (J_σ, ‖σ⁰(U(J_σ)) − σ̄ − sigma‖ / ‖sigma‖): the family has two parameters, so a general stress
    is carried only in the least-squares sense."""
    idx = (np.array([0, 0, 1]), np.array([0, 1, 1]))
    w = np.sqrt(_NORM_WEIGHT)
    target = w * sigma[idx]
    J = np.array(J0, dtype=float)
    if np.linalg.norm(J) < 1e-8:
        J = np.array([0.0, 1e-3])
    for _ in range(steps):
        eps = 1e-6 * max(1.0, float(np.linalg.norm(J)))
        probes = J + np.concatenate([np.zeros((1, 2)), eps * np.eye(2), -eps * np.eye(2)])
        S = uniform_stress(probes, merge_weight) - sigma_bg
        vals = w * S[:, idx[0], idx[1]]
        r = vals[0] - target
        jac = ((vals[1:3] - vals[3:5]) / (2 * eps)).T
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        J = J + step
        if np.linalg.norm(step) < 1e-9 * max(1.0, float(np.linalg.norm(J))):
            break
    r = w * (uniform_stress(J, merge_weight) - sigma_bg)[idx] - target
    return J, float(np.linalg.norm(r) / np.linalg.norm(target))


# ---------------------------------------------------------------------------------------------
# the check
# ---------------------------------------------------------------------------------------------
@dataclass
class WindowResult:
    """One window's fits.  Linearised file: ``iso`` fits σ − σ̄ in the paper's form, ``general``
    the 18 constants, ``theory_residual`` is that of the derived K, L (no fitted constant).
    Nonlinear file: see :func:`check`."""
    window: Window
    iso: IsotropicFit
    theory_residual: float
    general: GeneralFit | None = None
    J_mean: np.ndarray | None = None
    local: dict[str, Any] = field(default_factory=dict)


@dataclass
class Check:
    """The check of one file: ``windows`` of one kind (squares or distance bins)."""
    label: str
    linearized: bool
    background: np.ndarray
    derived: dict[str, Any]
    windows: list[WindowResult]
    kind: str
    gradient_order: int
    laws: dict[str, Any] = field(default_factory=dict)


def _derived(background: np.ndarray, merge_weight: float) -> dict[str, Any]:
    e = lsx.expansion(background, merge_weight)
    pc = lsc.paper_constants(background, merge_weight)
    return dict(expansion=e, K=e.K, L=e.L, A=pc["A"], B=pc["B"], nu=pc["nu"], E=pc["E"],
                lame_lambda=pc["lame_lambda"], lame_mu=pc["lame_mu"], L_residual=pc["L_residual"])


def _take(f: Fields, w: Window) -> tuple[np.ndarray, ...]:
    m = w.mask
    return f.J[m], f.J_total[m], f.gradJ[m], f.sigma[m], f.P[m]


def check(out: OutputFile, *, label: str | None = None, windows: str = "squares",
          size: float = 4.0, load_margin: float = 4.0, wall_margin: float = 4.0,
          edges: Sequence[float] | None = None, gradient_order: int = 2,
          general: bool | None = None) -> Check:
    """Fit the relation in the windows of ``out`` and compare with the derived constants.

    ``windows``: ``"squares"`` (side ``size``, :func:`square_windows`) or ``"bins"`` (annuli about
    the load, :func:`distance_bins`, ``edges`` default :func:`geometric_edges` from
    ``load_margin``).  ``general``: also fit the 18 constants (default: for bins; small squares
    do not resolve them, see :class:`GeneralFit`).

    A linearised file is compared with ``expansion(P̄)``.  A nonlinear one also with the local
    uniform state U(J) of every node (J = N P there): its stress σ⁰(U(J)) and moduli L(U(J)).
    ``local`` then holds the residuals, relative to ‖σ − σ̄‖, of ``lin`` (σ̄ + L(P̄)∇J),
    ``zeroth`` (σ⁰(U(J))), ``first`` (σ⁰(U(J)) + L(U(J))∇J node by node, the nonlinear
    first-order theory, nothing fitted), ``first_bg`` (σ⁰(U(J)) + L(P̄)∇J), and the fits of the
    remainder σ − σ⁰(U(J)) in the paper's form (``fit``: ν, A, B, residual) and with a free
    coefficient c of σ⁰(U(J)) − σ̄ (``fit_c``); ``nu_U`` is paper_constants(U(J̄_w))['nu'] (the
    isotropic projection of L at the window's mean current J̄_w) and ``nu_U_seen`` the
    paper-form fit of L(U(J))∇J on the window's own nodes (what the fit would give if the
    theory were exact).  ``J_sigma``, ``nu_U_sigma``, ``sigma_mismatch``: the uniform state
    whose stress is nearest to the window's mean stress (:func:`uniform_state_with_stress`), the
    literal "uniform state carrying the local stress", and how far its stress misses.
    """
    merge_weight = float(out.scene["model"].get("merge_weight", 1.0))
    f = fields(out, gradient_order)
    derived = _derived(f.background, merge_weight)
    e0 = derived["expansion"]
    if windows == "squares":
        wins = square_windows(f, size, load_margin=load_margin, wall_margin=wall_margin)
    elif windows == "bins":
        stop = max(float(np.max(f.load_distance()[usable(f, load_margin, wall_margin)])),
                   load_margin * 1.01)
        wins = distance_bins(f, list(edges) if edges is not None
                             else geometric_edges(load_margin, stop), wall_margin=wall_margin)
    else:
        raise ValueError(f"windows must be 'squares' or 'bins', not {windows!r}")
    if general is None:
        general = windows == "bins"
    sigma_bg = np.einsum("abk,k->ab", lsx.DYADS, f.background)
    zeroth = grad_local = None
    if not f.linearized:
        ok = f.valid
        zeroth = np.full(f.sigma.shape, np.nan)
        grad_local = np.full(f.sigma.shape, np.nan)
        U = uniform_states(f.J_total[ok], merge_weight)
        zeroth[ok] = np.einsum("abk,nk->nab", lsx.DYADS, U) - sigma_bg
        grad_local[ok] = np.einsum("nabcd,ncd->nab", gradient_moduli(U, merge_weight), f.gradJ[ok])
    results = []
    for w in wins:
        J, Jt, G, S, _ = _take(f, w)
        res = WindowResult(window=w, iso=fit_isotropic(G, S),
                           theory_residual=relative_residual(S, lsx.large_scale_stress(J, G, e0)),
                           general=fit_general(J, G, S) if general else None,
                           J_mean=Jt.mean(axis=0))
        if zeroth is not None:
            Z, GU = zeroth[w.mask], grad_local[w.mask]
            Uw = uniform_states(res.J_mean, merge_weight)
            pcw = lsc.paper_constants(Uw, merge_weight)
            grad_bg = lsx.large_scale_stress(np.zeros_like(J), G, e0)
            seen = fit_isotropic(G, GU)
            fit = fit_isotropic(G, S - Z)
            fit_c = fit_isotropic(G, S, extra=Z)
            norm = tensor_norm(S)
            J_sig, mismatch = uniform_state_with_stress(S.mean(axis=0), res.J_mean, sigma_bg,
                                                        merge_weight)
            res.local = dict(
                J_sigma=J_sig, sigma_mismatch=mismatch,
                nu_U_sigma=lsc.paper_constants(uniform_states(J_sig, merge_weight), merge_weight)["nu"],
                U=Uw, phi=float(Uw.sum()), phi_local=float(f.P[w.mask].sum(axis=1).mean()),
                nu_U=pcw["nu"], A_U=pcw["A"], B_U=pcw["B"], L_anisotropy_U=pcw["L_residual"],
                nu_U_seen=seen.nu, A_U_seen=seen.A,
                lin=tensor_norm(S - grad_bg) / norm, zeroth=tensor_norm(S - Z) / norm,
                first=tensor_norm(S - Z - GU) / norm, first_bg=tensor_norm(S - Z - grad_bg) / norm,
                fit=dict(nu=fit.nu, nu_error=fit.nu_error, A=fit.A, B=fit.B,
                         residual=tensor_norm(S - Z - isotropic_stress(
                    G, fit.lame_lambda, fit.lame_mu)) / norm),
                fit_c=dict(c=fit_c.extra, nu=fit_c.nu, A=fit_c.A, residual=fit_c.residual))
        results.append(res)
    result = Check(label=label or out.path.stem, linearized=f.linearized, background=f.background,
                   derived=derived, windows=results, kind=windows, gradient_order=gradient_order)
    result.laws = residual_laws(result)
    return result


# ---------------------------------------------------------------------------------------------
# summaries
# ---------------------------------------------------------------------------------------------
def digits(value: float, reference: float) -> float:
    """Digits of agreement, −log10 |value/reference − 1| (inf when equal)."""
    rel = abs(value / reference - 1.0)
    return float("inf") if rel == 0 else -math.log10(rel)


def power_law(r: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares ``y = c r^p`` in log–log: (p, c)."""
    lr, ly = np.log(np.asarray(r, float)), np.log(np.asarray(y, float))
    p, lc = np.polyfit(lr, ly, 1)
    return float(p), float(math.exp(lc))


def residual_laws(c: Check, r_min: float = 6.0) -> dict[str, Any]:
    """Power laws of the residuals against the windows' mean distance, over windows with
    distance ≥ ``r_min`` (well clear of the load's fast modes): for a linearised file those of
    the derived relation and of the fits, for a nonlinear one those of σ⁰(U(J)) + L(U(J))∇J and
    of the local paper-form fit."""
    rows = [w for w in c.windows if w.window.distance >= r_min]
    if len(rows) < 3:
        return {}
    r = [w.window.distance for w in rows]
    laws: dict[str, Any] = {"r_min": r_min, "windows": len(rows)}
    if c.linearized:
        series = {"theory": [w.theory_residual for w in rows]}
        if np.linalg.norm(c.derived["K"]) < 1e-12:
            series["iso_fit"] = [w.iso.residual for w in rows]
        if all(w.general is not None for w in rows):
            series["general_fit"] = [w.general.residual for w in rows]
    else:  # the linear relation's residuals do not fall on a nonlinear solution
        series = {"first": [w.local["first"] for w in rows],
                  "local_fit": [w.local["fit"]["residual"] for w in rows]}
    for name, y in series.items():
        if all(v > 0 and np.isfinite(v) for v in y):
            laws[name] = dict(zip(("power", "coefficient"), power_law(r, y)))
    return laws


def summary(c: Check) -> dict[str, Any]:
    """JSON-ready summary: derived constants, each window's fits, the residual laws."""
    d = c.derived
    out: dict[str, Any] = {
        "label": c.label, "linearized": c.linearized, "background": c.background.tolist(),
        "windows_kind": c.kind, "gradient_order": c.gradient_order,
        "derived": {"A": d["A"], "B": d["B"], "nu": d["nu"], "E": d["E"], "K": d["K"].tolist(),
                    "L": d["L"].tolist()},
        "laws": c.laws, "windows": []}
    for w in c.windows:
        row: dict[str, Any] = {
            "label": w.window.label, "x": w.window.x, "z": w.window.z, "nodes": w.window.nodes,
            "distance": w.window.distance, "distance_range": list(w.window.distance_range),
            "A": w.iso.A, "B": w.iso.B, "nu": w.iso.nu, "nu_error": w.iso.nu_error,
            "iso_residual": w.iso.residual,
            "theory_residual": w.theory_residual, "J": w.J_mean.tolist()}
        if w.general is not None:
            row.update(K=w.general.K.tolist(), L=w.general.L.tolist(),
                       general_residual=w.general.residual, general_condition=w.general.condition)
        if w.local:
            row["local"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                            for k, v in w.local.items()}
        out["windows"].append(row)
    return out


def print_table(c: Check, stream=None) -> None:
    """The fit table of one check on ``stream`` (stdout)."""
    import sys
    stream = stream or sys.stdout
    d = c.derived
    say = lambda s="": print(s, file=stream)  # noqa: E731
    kind = "linearised" if c.linearized else "nonlinear"
    say(f"\n{c.label}: constitutive relation, {kind}, background {np.round(c.background, 4).tolist()}"
        f", {c.kind}, gradient order {c.gradient_order}")
    say(f"  derived: A {d['A']:.6g}  B {d['B']:.6g}  ν {d['nu']:.6g}  |K| {np.linalg.norm(d['K']):.3g}"
        f"  (L anisotropy {d['L_residual']:.2g})")
    if c.linearized:
        nK, nL = np.linalg.norm(d["K"]), np.linalg.norm(d["L"])
        iso = nK < 1e-12
        head = f"  {'window':>16} {'r':>6} {'nodes':>6}"
        if iso:
            head += f" {'A':>10} {'B':>9} {'ν':>8} {'res fit':>9}"
        head += f" {'res derived':>11}"
        if any(w.general is not None for w in c.windows):
            head += (f" {'res K,L':>9} {'|ΔK|' if iso else '|ΔK|/|K|':>9} {'|ΔL|/|L|':>9}"
                     + ("" if iso else f" {'mod gauge':>9}") + f" {'cond':>8}")
        say(head)
        for w in c.windows:
            line = f"  {w.window.label:>16} {w.window.distance:6.2f} {w.window.nodes:6d}"
            if iso:
                line += f" {w.iso.A:10.6f} {w.iso.B:9.5f} {w.iso.nu:8.5f} {w.iso.residual:9.2e}"
            line += f" {w.theory_residual:11.2e}"
            if w.general is not None:
                dK = np.linalg.norm(w.general.K - d["K"]) / (1.0 if iso else nK)
                dL = w.general.L - d["L"]
                line += f" {w.general.residual:9.2e} {dK:9.2e} {np.linalg.norm(dL) / nL:9.2e}"
                if not iso:
                    line += f" {np.linalg.norm(gauge_free(dL, d['K'])) / nL:9.2e}"
                line += f" {w.general.condition:8.2g}"
            say(line)
    else:
        say(f"  {'window':>12} {'x':>6} {'z':>6} {'|J|':>6} {'ν fit':>8} {'ν U seen':>8} "
            f"{'ν U':>7} {'c':>6} {'res lin':>8} {'res U0':>8} {'res U0+L̄':>8} {'res U1':>8} "
            f"{'res fit':>8}")
        for w in c.windows:
            lo = w.local
            say(f"  {w.window.label:>12} {w.window.x:6.1f} {w.window.z:6.1f} "
                f"{np.linalg.norm(w.J_mean):6.3f} {lo['fit']['nu']:8.4f} {lo['nu_U_seen']:8.4f} "
                f"{lo['nu_U']:7.4f} {lo['fit_c']['c']:6.3f} {lo['lin']:8.2e} {lo['zeroth']:8.2e} "
                f"{lo['first_bg']:8.2e} {lo['first']:8.2e} {lo['fit']['residual']:8.2e}")
    for name, law in c.laws.items():
        if isinstance(law, dict):
            say(f"  residual {name} ∝ r^{law['power']:.2f} (r ≥ {c.laws['r_min']:g}, "
                f"{c.laws['windows']} windows)")


# ---------------------------------------------------------------------------------------------
# the figure
# ---------------------------------------------------------------------------------------------
def _window_map(c: Check, values: Sequence[float], shape_from: np.ndarray) -> np.ndarray:
    grid = np.full(shape_from.shape, np.nan)
    for w, v in zip(c.windows, values):
        grid[w.window.mask] = v
    return grid


def constitutive_figure(c: Check, out: OutputFile, path: Path) -> Path:
    """Maps over the domain, one value per window (PNG).

    Nonlinear file: top row the fitted ν (paper form, fitted to σ − σ⁰(U(J))), the local uniform
    state's ν as the fit sees it (the same fit of L(U(J))∇J) and its isotropic projection
    ν(U(J̄)); bottom row the residuals of the fit, of the nonlinear first-order theory
    σ⁰(U(J)) + L(U(J))∇J (nothing fitted) and of the linear relation σ̄ + L(P̄)∇J.
    Linearised file: the fitted ν, the fit's and the derived constants' residuals, and |J̄|.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    if c.linearized:
        rows = [[("ν fitted (paper form)", [w.iso.nu for w in c.windows], "nu"),
                 ("|J̄| (window mean)", [float(np.linalg.norm(w.J_mean)) for w in c.windows], None)],
                [("residual of the fit", [w.iso.residual for w in c.windows], "log"),
                 ("residual, derived constants", [w.theory_residual for w in c.windows], "log")]]
    else:
        rows = [[("ν fitted to σ − σ⁰(U(J))", [w.local["fit"]["nu"] for w in c.windows], "nu"),
                 ("ν of U(J), as the fit sees L(U(J))∇J", [w.local["nu_U_seen"] for w in c.windows], "nu"),
                 ("ν of U(J̄): isotropic projection of L", [w.local["nu_U"] for w in c.windows], "nu")],
                [("residual of the fit", [w.local["fit"]["residual"] for w in c.windows], "log"),
                 ("residual, σ⁰(U(J)) + L(U(J))∇J (no fit)", [w.local["first"] for w in c.windows], "log"),
                 ("residual, linear relation σ̄ + L(P̄)∇J", [w.local["lin"] for w in c.windows], "log")]]
    ncol = len(rows[0])
    fig = Figure(figsize=(max(4.2 * ncol, 10.0), 6.4), dpi=80)
    FigureCanvasAgg(fig)
    every = [p for row in rows for p in row]
    nus = [v for _, vals, k in every if k == "nu" for v in vals if np.isfinite(v)]
    logs = [v for _, vals, k in every if k == "log" for v in vals if np.isfinite(v) and v > 0]
    extent = (float(np.nanmin(out.x)), float(np.nanmax(out.x)), float(out.z.max()), 0.0)
    for n, (title, values, kind) in enumerate(every):
        ax = fig.add_subplot(2, ncol, n + 1)
        kw: dict[str, Any] = {}
        if kind == "log" and logs:
            kw["norm"] = LogNorm(vmin=min(logs), vmax=max(logs))
        elif kind == "nu" and nus:
            kw.update(vmin=min(nus), vmax=max(nus))
        im = ax.imshow(_window_map(c, values, out.x), extent=extent, aspect="auto",
                       interpolation="nearest", cmap="viridis", **kw)
        fig.colorbar(im, ax=ax, format="%.5f" if kind == "nu" else None)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x  [λ]", fontsize=8)
        ax.set_ylabel("z  [λ]", fontsize=8)
        for x0 in (ld.x for ld in out.loads):
            ax.plot([x0], [0.0], "rv", ms=6, clip_on=False)
    kind = "linearised" if c.linearized else "nonlinear"
    loads = ", ".join(f"F = {ld.force:g}" for ld in out.loads)
    fig.suptitle(f"{c.label} ({kind}, {loads}): σ = K J + L∇J fitted in {c.kind}; "
                 f"ν of the background {c.derived['nu']:.4g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    return path


# ---------------------------------------------------------------------------------------------
# fcm-post --constitutive
# ---------------------------------------------------------------------------------------------
#: fcm-post's defaults: gradient order, the smallest distance from the load (λ) of the annuli
#: for linearised and nonlinear files, the distance kept from walls, the squares of the maps.
POST_ORDER = 4
POST_LOAD_MARGIN = {True: 2.0, False: 4.0}
POST_WALL_MARGIN = 4.0


def post_size(out: OutputFile) -> float:
    """Side of the squares of the figure: 4 λ, or larger so that about 16 fit across the width."""
    return max(4.0, round(out.nx * out.spacing / 16.0))


def post(outs: Sequence[OutputFile], labels: Sequence[str], out_dir: Path,
         figures: list[str]) -> dict[str, Any]:
    """What ``fcm-post --constitutive`` does for every file with loads: the fit table in annuli
    about the load (stdout), a map figure ``LABEL_constitutive.png`` in squares, and the JSON
    section returned (``{label: {"bins": summary, "squares": summary}}``)."""
    section: dict[str, Any] = {}
    for out, label in zip(outs, labels):
        if not out.loads:
            continue
        linear = bool(out.scene["model"].get("linearize", False))
        margin = POST_LOAD_MARGIN[linear]
        try:
            annuli = check(out, label=label, windows="bins", gradient_order=POST_ORDER,
                           load_margin=margin, wall_margin=POST_WALL_MARGIN)
            squares = check(out, label=label, windows="squares", size=post_size(out),
                            gradient_order=POST_ORDER, load_margin=margin,
                            wall_margin=POST_WALL_MARGIN)
        except ValueError as exc:  # e.g. a background the expansion does not cover
            print(f"\n{label}: constitutive relation not checked ({exc})")
            continue
        if not annuli.windows:
            print(f"\n{label}: constitutive relation not checked (no nodes {margin:g} from the "
                  f"load and {POST_WALL_MARGIN:g} from the walls)")
            continue
        print_table(annuli)
        entry = {"bins": summary(annuli), "squares": summary(squares), "figure": None}
        if squares.windows:
            name = f"{label}_constitutive.png"
            constitutive_figure(squares, out, out_dir / name)
            figures.append(name)
            entry["figure"] = name
        section[label] = entry
    return section
