"""Cleaning demonstrations by their final poses (paper eqs. 11-12), fitted leave-one-out.

The final probe pose of every demonstration becomes a 6-vector: its position (metres, in the common
reference frame) and the rotation vector of its rotation relative to the chordal mean rotation of all
final poses (radians), so that rotations are compared as rotations (no wrap-around at +-pi).  Each DoF is
normalized to [0, 1] over the demonstrations (eq. 11's normalization); a DoF that does not vary is left
out of the test.

The paper fits the Gaussian of eq. 11 on all demonstrations, including the one it tests.  That in-sample
squared Mahalanobis distance (maximum-likelihood covariance) is bounded by K - 1 (9 for K = 10), below the
5 % chi-squared thresholds of 4 or 6 DoF (9.49, 12.59), so it can never reject one of ten demonstrations.  Here each
demonstration k is tested against the Gaussian fitted on the OTHER K - 1 (leave-one-out).  With m = K - 1
samples the squared Mahalanobis distance d^2 of a new draw is not chi-squared but follows
``(m / (m + 1)) (m - p) / (p (m - 1)) d^2 ~ F(p, m - p)`` (Hotelling's predictive T^2), which tends to
chi-squared(p) as m grows; the test uses this exact finite-sample law at the chosen significance level
(``test="chi2"`` uses the paper's chi-squared threshold on the leave-one-out d^2 instead).  With too few
demonstrations for a full covariance (m <= p + 1) the test uses a diagonal covariance: each DoF's
leave-one-out t statistic ``(x - mean) / (s sqrt(1 + 1/m)) ~ t(m - 1)``, combined by the largest |t|
with a Sidak correction.  Rejections are returned (and reported by the CLI), never dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sonographer.errors import DataError
from sonographer.models.ranking import rotation_vectors


def mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations ``R`` (K, 3, 3): the rotation closest to their arithmetic mean."""
    U, _, Vt = np.linalg.svd(np.sum(R, axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def final_pose_vectors(final_X_RefI: np.ndarray) -> np.ndarray:
    """(K, 4, 4) final poses -> (K, 6): position (m) and rotation vector relative to the mean rotation (rad)."""
    X = np.asarray(final_X_RefI, dtype=float)
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise DataError(f"final poses must be (K, 4, 4); got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise DataError("a final pose holds NaN or infinite values")
    R_mean = mean_rotation(X[:, :3, :3])
    return np.concatenate([X[:, :3, 3], rotation_vectors(np.einsum("ji,njk->nik", R_mean, X[:, :3, :3]))], axis=1)


def normalize_per_dof(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min-max normalization of each column to [0, 1]; returns (normalized, mask of varying columns)."""
    values = np.asarray(values, dtype=float)
    lo, hi = values.min(axis=0), values.max(axis=0)
    span = hi - lo
    varying = span > 1e-12 * np.maximum(1.0, np.abs(hi))
    normalized = np.zeros_like(values)
    normalized[:, varying] = (values[:, varying] - lo[varying]) / span[varying]
    return normalized, varying


@dataclass
class CleaningResult:
    """Outcome of :func:`clean_demonstrations`.

    Attributes:
        kept: (K,) bool, True for demonstrations inside the confidence region.
        statistic: (K,) leave-one-out squared Mahalanobis distance d^2 ("full") or largest |t| ("diagonal").
        p_value: (K,) probability of a statistic at least this large for a demonstration like the others.
        threshold: the statistic's rejection threshold at ``significance``.
        covariance: "full" or "diagonal"; test: "hotelling" or "chi2".
        significance: the significance level; dofs_used: indices of the DoFs that entered the test.
    """

    kept: np.ndarray
    statistic: np.ndarray
    p_value: np.ndarray
    threshold: float
    covariance: str
    test: str
    significance: float
    dofs_used: list[int] = field(default_factory=list)

    @property
    def rejected(self) -> list[int]:
        """Indices of the rejected demonstrations."""
        return [int(k) for k in np.flatnonzero(~self.kept)]

    def to_dict(self) -> dict:
        return {"kept": self.kept.tolist(), "rejected": self.rejected, "statistic": self.statistic.tolist(),
                "p_value": self.p_value.tolist(), "threshold": self.threshold, "covariance": self.covariance,
                "test": self.test, "significance": self.significance, "dofs_used": self.dofs_used}


def clean_demonstrations(final_poses: np.ndarray, significance: float = 0.05, covariance: str = "auto",
                         test: str = "hotelling") -> CleaningResult:
    """Leave-one-out confidence test of each demonstration's final pose (eqs. 11-12).

    Args:
        final_poses: (K, 4, 4) final probe poses in one reference frame, or (K, d) pose vectors.
        significance: the test's level (0.05 in the paper).
        covariance: "full", "diagonal" or "auto" (full when K - 1 > p + 1 for p varying DoFs).
        test: "hotelling" (exact finite-sample law of the leave-one-out d^2) or "chi2" (the paper's
            chi-squared(p) threshold applied to the leave-one-out d^2); full covariance only.
    """
    from scipy import stats

    P = np.asarray(final_poses, dtype=float)
    if P.ndim == 3:
        P = final_pose_vectors(P)
    if P.ndim != 2:
        raise DataError(f"final poses must be (K, 4, 4) or (K, d); got {np.shape(final_poses)}")
    if not np.all(np.isfinite(P)):
        raise DataError("a final pose holds NaN or infinite values")
    K = P.shape[0]
    if K < 3:
        raise DataError(f"cleaning needs at least 3 demonstrations, got {K}")
    if not 0.0 < significance < 1.0:
        raise DataError(f"significance must be in (0, 1), got {significance}")
    Z, varying = normalize_per_dof(P)
    Z = Z[:, varying]
    p = Z.shape[1]
    m = K - 1
    if covariance == "auto":
        covariance = "full" if m > p + 1 else "diagonal"
    if covariance not in ("full", "diagonal"):
        raise DataError(f"covariance must be 'full', 'diagonal' or 'auto', not {covariance!r}")
    if test not in ("hotelling", "chi2"):
        raise DataError(f"test must be 'hotelling' or 'chi2', not {test!r}")
    statistic = np.zeros(K)
    p_value = np.ones(K)
    if p == 0:
        return CleaningResult(np.ones(K, bool), statistic, p_value, float("inf"), covariance, test, significance, [])
    if covariance == "full":
        if m <= p:
            raise DataError(f"a full covariance of {p} DoFs needs more than {p + 1} demonstrations, got {K}; "
                            "use covariance='diagonal'")
        for k in range(K):
            others = np.delete(Z, k, axis=0)
            mean = others.mean(axis=0)
            S = np.cov(others, rowvar=False).reshape(p, p) + 1e-12 * np.eye(p)
            r = Z[k] - mean
            statistic[k] = float(r @ np.linalg.solve(S, r))
            if test == "hotelling":
                f = statistic[k] * (m / (m + 1)) * (m - p) / (p * (m - 1))
                p_value[k] = float(stats.f.sf(f, p, m - p))
            else:
                p_value[k] = float(stats.chi2.sf(statistic[k], p))
        if test == "hotelling":
            threshold = float(stats.f.isf(significance, p, m - p) * p * (m - 1) / (m - p) * (m + 1) / m)
        else:
            threshold = float(stats.chi2.isf(significance, p))
    else:
        for k in range(K):
            others = np.delete(Z, k, axis=0)
            s = np.maximum(others.std(axis=0, ddof=1), 1e-12)
            t = np.abs(Z[k] - others.mean(axis=0)) / (s * np.sqrt(1.0 + 1.0 / m))
            statistic[k] = float(t.max())
            p_single = 2.0 * stats.t.sf(statistic[k], m - 1)
            p_value[k] = float(1.0 - (1.0 - p_single) ** p)
        alpha_single = 1.0 - (1.0 - significance) ** (1.0 / p)
        threshold = float(stats.t.isf(alpha_single / 2.0, m - 1))
    kept = p_value >= significance
    return CleaningResult(kept, statistic, p_value, threshold, covariance, test, significance,
                          [int(i) for i in np.flatnonzero(varying)])
