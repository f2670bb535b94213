"""The conditional-logit datafit: the mean negative log-likelihood of the moth policy.

For samples i = 1..n with feature matrices ``F[i]`` of shape (n_actions, n_features) and
observed actions ``y[i]``, the Boltzmann policy of paper Eq. (2) gives the scores
``U[i, u] = F[i, u] @ theta`` and the per-sample negative log-likelihood (Eq. 5)::

    nll_i(theta) = logsumexp_u U[i, u] - U[i, y_i]

The datafit is their (optionally weighted) MEAN, the scale on which the published
lambda = 0.0053 lives (``reference-conventions.md`` section 6; the paper's Eq. 7 writes the
sum)::

    L(theta) = sum_i w_i nll_i(theta) / sum_i w_i

With p_i = softmax(U[i]) (the policy at sample i):

* gradient   g(theta) = sum_i w_i F[i]' (p_i - e_{y_i}) / W,
* Hessian    H(theta) = sum_i w_i F[i]' (diag(p_i) - p_i p_i') F[i] / W,

so ``g(0)`` fixes lambda_max = ||g(0)||_inf, the smallest L1 weight for which theta = 0 is
optimal. The convex conjugate of log-sum-exp is the negative entropy on the simplex, which
gives the dual of the L1-penalised problem used for every solver's duality gap
(:meth:`ConditionalLogit.duality_gap`).

No function here loops over samples.
"""

from __future__ import annotations

import numpy as np
from scipy.special import entr, logsumexp, softmax

from ..core.errors import InputError
from ..core.reporting import announce_compiling

__all__ = ["ConditionalLogit"]

try:  # compiled kernels: one fused pass over the data per call
    import numba

    _HAVE_NUMBA = True
    _njit = numba.njit
    announce_compiling()  # one line on stderr when the kernels below compile (once per install)
except ImportError:  # pragma: no cover - numba is a dependency; numpy fallback kept
    _HAVE_NUMBA = False

    def _njit(*args, **kwargs):  # the kernels are then plain (unused) Python functions
        return lambda f: f

#: Number of sample chunks the compiled kernels sum separately (pairwise-style summation,
#: which keeps the rounding error of a mean over ~1e6 terms small).
N_CHUNKS = 8


# The kernels are module-level functions so that numba's on-disk cache (``cache=True``) finds
# them again in the next process. Defined inside a function (a closure over the inlined
# ``_row_scores`` dispatcher) they were keyed on the pickled closure, which differs in every
# process: each process compiled them again (~10-20 s) and added new ``.nbc`` files. Nothing
# is compiled at import: numba compiles (or loads from the cache) at the first call.
#
# The kernels are serial: on a shared 2-core machine a threaded kernel ran 3x slower than the
# serial one whenever another process held a core (measured); parallelism is spent across
# folds, chunks of lambdas and bootstrap replicates instead. N_CHUNKS is frozen into the
# compiled code (and its cache) as a constant.


@_njit(cache=True, inline="always")
def _row_scores(F, i, theta, s):
    # s[u] = F[i, u] @ theta for every action; returns max_u s[u] (for a stable lse)
    m, p = F.shape[1], F.shape[2]
    mx = -np.inf
    for u in range(m):
        v = 0.0
        for j in range(p):
            v += F[i, u, j] * theta[j]
        s[u] = v
        if v > mx:
            mx = v
    return mx


@_njit(cache=True)
def _value_kernel(F, y, w, theta):
    # L(theta): the weighted sum of the per-sample NLL, in N_CHUNKS partial sums
    n, m, p = F.shape
    out = np.zeros(N_CHUNKS)
    for c in range(N_CHUNKS):
        acc = 0.0
        s = np.empty(m)
        for i in range(c * n // N_CHUNKS, (c + 1) * n // N_CHUNKS):
            mx = _row_scores(F, i, theta, s)
            z = 0.0
            for u in range(m):
                z += np.exp(s[u] - mx)
            acc += w[i] * (mx + np.log(z) - s[y[i]])
        out[c] = acc
    return out.sum()


@_njit(cache=True)
def _deriv_kernel(F, y, w, theta, want_hess, negent, py):
    # value, gradient, (Hessian), and per sample: sum_u p log p (negent) and p_{y_i} (py)
    n, m, p = F.shape
    vals = np.zeros(N_CHUNKS)
    grads = np.zeros((N_CHUNKS, p))
    hess = np.zeros((N_CHUNKS, p * p))
    for c in range(N_CHUNKS):
        s = np.empty(m)
        e = np.empty(m)
        fbar = np.empty(p)
        g = np.zeros(p)
        H = np.zeros(p * p)
        acc = 0.0
        for i in range(c * n // N_CHUNKS, (c + 1) * n // N_CHUNKS):
            mx = _row_scores(F, i, theta, s)
            z = 0.0
            for u in range(m):
                e[u] = np.exp(s[u] - mx)
                z += e[u]
            lse = mx + np.log(z)
            yi = y[i]
            wi = w[i]
            acc += wi * (lse - s[yi])
            for j in range(p):
                fbar[j] = 0.0
            ps = 0.0
            for u in range(m):
                pu = e[u] / z
                e[u] = pu
                ps += pu * s[u]
                for j in range(p):
                    fbar[j] += pu * F[i, u, j]
            negent[i] = ps - lse
            py[i] = e[yi]
            for j in range(p):
                g[j] += wi * (fbar[j] - F[i, yi, j])
            if want_hess:
                for u in range(m):
                    wpu = wi * e[u]
                    for j in range(p):
                        a = wpu * F[i, u, j]
                        for k in range(j + 1):
                            H[j * p + k] += a * F[i, u, k]
                for j in range(p):
                    a = wi * fbar[j]
                    for k in range(j + 1):
                        H[j * p + k] -= a * fbar[k]
        vals[c] = acc
        grads[c] = g
        hess[c] = H
    Ht = hess.sum(axis=0).reshape(p, p)
    for j in range(p):
        for k in range(j):
            Ht[k, j] = Ht[j, k]
    return vals.sum(), grads.sum(axis=0), Ht


def _as_problem(F, y, sample_weight):
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 3:
        raise InputError(
            f"F must be an array of shape (samples, actions, features). Got shape {F.shape} instead."
        )
    n, m, p = F.shape
    if n == 0:
        raise InputError("F has no samples (an empty data set).")
    if m < 2 or p < 1:
        raise InputError(
            f"F needs >= 2 actions and >= 1 feature. "
            f"Got shape {F.shape} instead."
        )
    if not np.all(np.isfinite(F)):
        raise InputError("F must be finite. Got NaN or inf entries.")
    y_arr = np.asarray(y)
    if y_arr.shape != (n,) or not np.issubdtype(y_arr.dtype, np.integer):
        raise InputError(
            f"y must be an integer array of shape ({n},). "
            f"Got {y_arr.dtype} array of shape {y_arr.shape} instead."
        )
    if n and (y_arr.min() < 0 or y_arr.max() >= m):
        raise InputError(
            f"y must hold actions in 0..{m - 1}. "
            f"Got values in {y_arr.min()}..{y_arr.max()} instead."
        )
    if sample_weight is None:
        w = None
    else:
        w = np.asarray(sample_weight, dtype=np.float64)
        if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InputError(
                f"sample_weight must be {n} finite floats >= 0 "
                f"with a positive sum."
            )
    return F, y_arr.astype(np.int64), w


class ConditionalLogit:
    """Mean negative log-likelihood of the Boltzmann policy (paper Eqs. 2 and 5).

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_actions, n_features)
        Features phi(x_i, u) of every sample and action (standardized).
    y : ndarray of shape (n_samples,)
        Observed action of every sample, in 0..n_actions - 1.
    sample_weight : ndarray of shape (n_samples,), optional
        Non-negative weights (bootstrap counts, fold masks); the mean is weighted.

    Notes
    -----
    The object caches the per-sample linear term; the arrays are not copied when they are
    already float64 / int64, so do not mutate them afterwards.
    """

    def __init__(self, F, y, sample_weight=None):
        self.F, self.y, self.sample_weight = _as_problem(F, y, sample_weight)
        self.F = np.ascontiguousarray(self.F)
        n, m, p = self.F.shape
        self.n_samples, self.n_actions, self.n_features = n, m, p
        self._w = (np.full(n, 1.0 / n) if self.sample_weight is None
                   else self.sample_weight / self.sample_weight.sum())
        #: F[i, y_i], shape (n, p): the linear term of the NLL.
        self.F_obs = self.F[np.arange(n), self.y]
        self._lin = self._w @ self.F_obs  # mean of F[i, y_i]
        self._F2 = self.F.reshape(n * m, p)
        self._last = None  # cache of the last compiled pass (theta, value, grad, H, negent, py)

    # ---- per-sample quantities ------------------------------------------------------
    def scores(self, theta) -> np.ndarray:
        """Scores U = F theta, shape (n_samples, n_actions) (the exponent of Eq. 2)."""
        return (self._F2 @ np.asarray(theta, dtype=np.float64)).reshape(self.n_samples, self.n_actions)

    def probabilities(self, theta) -> np.ndarray:
        """The policy p_i = mu(. | x_i; theta) of Eq. (2), shape (n_samples, n_actions)."""
        return softmax(self.scores(theta), axis=1)

    def nll_per_sample(self, theta) -> np.ndarray:
        """nll_i(theta) = logsumexp_u U[i, u] - U[i, y_i] (Eq. 5 term by term)."""
        U = self.scores(theta)
        return logsumexp(U, axis=1) - U[np.arange(self.n_samples), self.y]

    # ---- value and derivatives --------------------------------------------------------
    def value(self, theta) -> float:
        """The (weighted) mean negative log-likelihood L(theta)."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if _HAVE_NUMBA:
            return float(_value_kernel(self.F, self.y, self._w, theta))
        return float(self._w @ self.nll_per_sample(theta))

    def _pass(self, theta, want_hess: bool):
        """One compiled pass at theta, cached: (value, grad, hess or None, negent, py)."""
        c = self._last
        if c is not None and np.array_equal(c[0], theta) and (c[3] is not None or not want_hess):
            return c[1:]
        negent = np.empty(self.n_samples)
        py = np.empty(self.n_samples)
        val, g, H = _deriv_kernel(self.F, self.y, self._w, theta, want_hess, negent, py)
        self._last = (theta.copy(), float(val), g, H if want_hess else None, negent, py)
        return self._last[1:]

    def value_and_gradient(self, theta) -> tuple[float, np.ndarray]:
        """L(theta) and its gradient sum_i w_i F[i]' (p_i - e_{y_i}) in one pass."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if _HAVE_NUMBA:
            val, g = self._pass(theta, False)[:2]
            return val, g.copy()
        U = self.scores(theta)
        lse = logsumexp(U, axis=1)
        val = float(self._w @ (lse - U[np.arange(self.n_samples), self.y]))
        P = np.exp(U - lse[:, None])
        return val, self._expected(P) - self._lin

    def gradient(self, theta) -> np.ndarray:
        """Gradient of L at theta, shape (n_features,)."""
        return self.value_and_gradient(theta)[1]

    def _expected(self, P: np.ndarray) -> np.ndarray:
        # sum_i w_i F[i]' p_i  as one BLAS product
        return (P * self._w[:, None]).reshape(-1) @ self._F2

    def derivatives(self, theta) -> tuple[float, np.ndarray, np.ndarray]:
        """L(theta), gradient and Hessian in one pass over the data.

        The Hessian is sum_i w_i F[i]' (diag(p_i) - p_i p_i') F[i]: the per-sample
        curvature of log-sum-exp pulled back through the features.
        """
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if _HAVE_NUMBA:
            val, g, H = self._pass(theta, True)[:3]
            return val, g.copy(), H.copy()
        return self._derivatives_numpy(theta)

    def _derivatives_numpy(self, theta):
        U = self.scores(theta)
        lse = logsumexp(U, axis=1)
        val = float(self._w @ (lse - U[np.arange(self.n_samples), self.y]))
        P = np.exp(U - lse[:, None])
        WP = P * self._w[:, None]
        grad = WP.reshape(-1) @ self._F2 - self._lin
        # E_p[phi] per sample, shape (n, p)
        Fbar = np.matmul(P[:, None, :], self.F)[:, 0, :]
        H = (self._F2 * WP.reshape(-1, 1)).T @ self._F2 - (Fbar * self._w[:, None]).T @ Fbar
        return val, grad, 0.5 * (H + H.T)

    def hessian(self, theta) -> np.ndarray:
        """Hessian of L at theta, shape (n_features, n_features)."""
        return self.derivatives(theta)[2]

    def gradient_at_zero(self) -> np.ndarray:
        """g(0): the uniform policy's expected features minus the observed ones."""
        return self.gradient(np.zeros(self.n_features))

    def lambda_max(self) -> float:
        """||g(0)||_inf: theta = 0 solves the L1 problem for every lambda >= this."""
        return float(np.max(np.abs(self.gradient_at_zero())))

    # ---- duality -----------------------------------------------------------------------
    def dual_value(self, Q: np.ndarray) -> float:
        """Dual objective at probability rows Q: the weighted mean entropy of the rows.

        For Q with rows in the simplex and ||sum_i w_i F[i]'(q_i - e_{y_i})||_inf <= lam,
        Fenchel-Young (logsumexp(z) >= q'z + H(q)) gives L(theta) + lam ||theta||_1
        >= sum_i w_i H(q_i) for every theta: the dual of the L1-penalised problem.
        """
        return float(self._w @ entr(Q).sum(axis=1))

    def duality_gap(self, theta, lam: float, grad=None, value=None) -> float:
        """Duality gap of ``L + lam ||.||_1`` at theta, from the dual point built from theta.

        The dual point is q_i = c p_i(theta) + (1 - c) e_{y_i} with
        c = min(1, lam / ||g(theta)||_inf): a convex combination (so rows stay in the
        simplex) whose dual constraint sum_i w_i F[i]'(q_i - e_{y_i}) = c g(theta) has
        sup-norm <= lam. At the optimum c = 1 and the gap is 0.

        For lam = 0 the constraint is g = 0 exactly, which scaling cannot reach; c is then 1
        and the value returned is the gap of the nearby dual point, not a certificate.
        """
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if _HAVE_NUMBA:
            value, grad, _, negent, py = self._pass(theta, False)
        else:
            if value is None or grad is None:
                value, grad = self.value_and_gradient(theta)
            P = self.probabilities(theta)
            negent = -entr(P).sum(axis=1)
            py = P[np.arange(self.n_samples), self.y]
        gmax = float(np.max(np.abs(grad)))
        c = 1.0 if (lam == 0 or gmax <= lam) else lam / gmax
        primal = value + lam * float(np.abs(theta).sum())
        return primal - self._dual_from_stats(c, negent, py)

    def _dual_from_stats(self, c, negent, py) -> float:
        """Mean entropy of q_i = c p_i + (1 - c) e_{y_i} from sum_u p log p and p_y.

        sum_u q log q = c (negent - p_y log p_y) + c log(c) (1 - p_y) + q_y log q_y
        with q_y = c p_y + 1 - c (0 log 0 = 0).
        """
        qy = c * py + (1.0 - c)
        pylog = -entr(py)        # p_y log p_y
        qylog = -entr(qy)
        clogc = c * np.log(c) if c > 0 else 0.0
        qlogq = c * (negent - pylog) + clogc * (1.0 - py) + qylog
        return float(-(self._w @ qlogq))

    def subset(self, index=None, sample_weight=None) -> "ConditionalLogit":
        """A datafit on the samples ``index`` (array of ints or mask) or with new weights."""
        if index is None:
            return ConditionalLogit(self.F, self.y, sample_weight)
        return ConditionalLogit(self.F[index], self.y[index], sample_weight)
