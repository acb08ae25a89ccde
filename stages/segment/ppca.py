"""Probabilistic PCA and the windowed Mahalanobis distance H (seed 3.4, Barbic et al. 2004).

For a model fitted on frames [s, k) and the window [k, k+T):

    Sigma = sample covariance of the model frames, eigenpairs (lambda_j, v_j) descending;
    s_dim = the fewest components whose energy sum(lambda_1..s) / sum(lambda) exceeds tau;
    sigma^2 = mean of the discarded eigenvalues (the isotropic noise);
    C = V_s (Lambda_s - sigma^2 I) V_s^T + sigma^2 I        (Tipping & Bishop 1999)
    H = (1/T) sum_{i in window} (f_i - mean)^T C^-1 (f_i - mean).

The seed writes W = V_s S_s - sigma^2 I and C = (W W^T + sigma^2 I)/(m-1); with S_s the
singular values of the centred data that is the same model up to the sigma^2 shift on the
principal subspace (dimensionally, W must be V_s (S_s^2/(m-1) - sigma^2 I)^(1/2)), which is
what is implemented. H needs only sums over frames, so the model and window statistics
are running sums of f and f f^T: one step costs one D x D eigendecomposition, whatever
the window length.
"""

from __future__ import annotations

import numpy as np


def ppca_precision(cov: np.ndarray, tau: float) -> tuple[np.ndarray, int]:
    """C^-1 of the PPCA model of a covariance matrix, and the number of kept components."""
    lam, vec = np.linalg.eigh(cov)
    lam, vec = np.maximum(lam[::-1], 0.0), vec[:, ::-1]
    total = lam.sum()
    d = len(lam)
    if total <= 0:
        return np.eye(d) / 1e-12, 0
    energy = np.cumsum(lam) / total
    s = int(min(np.searchsorted(energy, tau, side="right") + 1, d - 1))
    sigma2 = max(float(lam[s:].mean()), total * 1e-9)
    vs = vec[:, :s]
    prec = vs @ np.diag(1.0 / np.maximum(lam[:s], sigma2)) @ vs.T
    prec += (np.eye(d) - vs @ vs.T) / sigma2
    return prec, s


class RunningStats:
    """Sum of frames and of their outer products over a growing or sliding set."""

    def __init__(self, dim: int) -> None:
        self.n = 0
        self.s1 = np.zeros(dim)
        self.s2 = np.zeros((dim, dim))

    def add(self, block: np.ndarray, sign: int = 1) -> None:
        self.n += sign * len(block)
        self.s1 += sign * block.sum(axis=0)
        self.s2 += sign * (block.T @ block)

    def mean(self) -> np.ndarray:
        return self.s1 / self.n

    def covariance(self) -> np.ndarray:
        mu = self.mean()
        return (self.s2 - self.n * np.outer(mu, mu)) / max(self.n - 1, 1)


def window_mahalanobis(window: RunningStats, mean: np.ndarray, prec: np.ndarray) -> float:
    """Mean squared Mahalanobis distance of the window's frames to (mean, C^-1)."""
    # sum_i (x_i - m)^T P (x_i - m) = tr(P S2) - 2 m^T P s1 + n m^T P m
    pm = prec @ mean
    total = np.einsum("ij,ij->", prec, window.s2) - 2.0 * pm @ window.s1 + window.n * mean @ pm
    return float(total / window.n)
