"""The compiled step loops of Algorithm 1 (``mothfit.refine.actor_critic`` drives them).

Two variants of one run, each one numba function (``cache=True``, ``nogil=True``) that takes
all its randomness as arguments (the start state and ``2 steps + 1`` uniforms), so that both
variants draw the same moves and actions from the same uniforms as long as their thetas agree:

* :func:`run_natural` (``variant="natural"``): the trace takes psi_k BEFORE it enters b and
  A, the critic solves with the new A and b, the actor steps with the new r:

      z' = rho z + psi_k;  b' = b + zeta ((g - a) z' - b);  A' = A + zeta (z' (psi_{k+1} - psi_k)' - A)
      a' = a + zeta (g - a);  r' = -A'^{-1} b';  theta += eta Gamma(r') ||psi_{k+1}||^2 r'

  (E[A] tends to minus the Fisher information G, r to the natural gradient G^{-1} grad J);
* :func:`run_published` (``variant="published"``): the step-4 script of the published code,
  step for step as ``reference-conventions.md`` section 8 describes it: every update from the
  values held BEFORE the step,

      a' = a + zeta (g - a);  z' = rho z + psi_k;  b' = b + zeta ((g - a) z - b)   (old z)
      A' = A + zeta (z (psi_{k+1} - psi_k)' - A)   (old z);  r' = -A^{-1} b   (old A, b)
      theta -= eta Gamma(r) ||psi_{k+1}||^2 r      (old r)

  so the actor steps at k = 1, 2, 3 are exactly zero (r_0 = 0, then b = 0) and
  E[A_k] = I / (k + 1).

The actor rule ``paper`` (``actor_code`` False) replaces ||psi_{k+1}||^2 r by
(psi_{k+1}' r) psi_{k+1}, with the same sign as the variant's own rule.

Both loops can record, after the steps listed in ``rec_k`` (ascending), the critic's r (the
one the next actor step uses), theta and a; an empty ``rec_k`` records nothing.
"""

from __future__ import annotations

import numba
import numpy as np

from ..policy.compiled import draw, raw_feature

__all__ = ["run_natural", "run_published"]


@numba.njit(cache=True, nogil=True)
def _features_policy(osd, of, cx, cy, h, up, kinds, thr, scale, energy, coef, F, mu):
    """Standardized-scale raw features F (19, p) / scale and mu (19,) at one state."""
    n_a = F.shape[0]
    p = F.shape[1]
    m = -np.inf
    for u in range(n_a):
        s = 0.0
        for f in range(p):
            v = raw_feature(kinds[f], thr[f], osd[cx, cy, h, u], of[cx, cy, h, u], u, up, energy)
            F[u, f] = v / scale[f]
            s += coef[f] * v
        mu[u] = s
        if s > m:
            m = s
    z = 0.0
    for u in range(n_a):
        mu[u] = np.exp(mu[u] - m)
        z += mu[u]
    for u in range(n_a):
        mu[u] /= z


@numba.njit(cache=True, nogil=True)
def _solve(A, b, out):
    """out = A^{-1} b by Gaussian elimination with partial pivoting; False if singular."""
    p = b.shape[0]
    M = A.copy()
    y = b.copy()
    for col in range(p):
        piv = col
        best = abs(M[col, col])
        for r in range(col + 1, p):
            if abs(M[r, col]) > best:
                best = abs(M[r, col])
                piv = r
        if not best > 1e-300:
            return False
        if piv != col:
            for j in range(p):
                t = M[col, j]
                M[col, j] = M[piv, j]
                M[piv, j] = t
            t = y[col]
            y[col] = y[piv]
            y[piv] = t
        for r in range(col + 1, p):
            fct = M[r, col] / M[col, col]
            if fct != 0.0:
                for j in range(col, p):
                    M[r, j] -= fct * M[col, j]
                y[r] -= fct * y[col]
    for r in range(p - 1, -1, -1):
        s = y[r]
        for j in range(r + 1, p):
            s -= M[r, j] * out[j]
        out[r] = s / M[r, r]
    for r in range(p):
        if not np.isfinite(out[r]):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _next_action(osd, of, hidx, kinds, thr, scale, energy, coef, cx, cy, h, up, x, F, mu, cmu, psi):
    """Draw u ~ mu(. | cx, cy, h, up) with the uniform x and write psi(x, u) into ``psi``."""
    n_a = F.shape[0]
    p = F.shape[1]
    _features_policy(osd, of, cx, cy, hidx[h], up, kinds, thr, scale, energy, coef, F, mu)
    acc = 0.0
    for u in range(n_a):
        acc += mu[u]
        cmu[u] = acc
    u_n = draw(cmu, x * acc)
    for f in range(p):
        s = 0.0
        for v in range(n_a):
            s += mu[v] * F[v, f]
        psi[f] = F[u_n, f] - s
    return u_n


@numba.njit(cache=True, nogil=True)
def _record(ri, k, rec_k, rec_r, rec_theta, rec_a, r, theta, a):
    """Store r, theta and a after step k if k is the next step of ``rec_k``; the next index."""
    if ri < rec_k.shape[0] and rec_k[ri] == k:
        for f in range(r.shape[0]):
            rec_r[ri, f] = r[f]
            rec_theta[ri, f] = theta[f]
        rec_a[ri] = a
        return ri + 1
    return ri


@numba.njit(cache=True, nogil=True)
def run_natural(osd, of, hidx, kinds, thr, scale, energy, R, cdf, dx, dy, theta0, a0,
                cx, cy, h, up, uniforms, steps, rho, c, eta_first, D, actor_code, record_every, trace,
                rec_k, rec_r, rec_theta, rec_a):
    """One run of the natural variant (module docstring): theta, a, n_singular, r, A, b.

    The loop of the code behind every refinement before the variants were named, kept
    operation for operation (the tests follow it step for step with a numpy transcription of
    its update equations); only the recording after each step is new.
    """
    n_x, n_y = R.shape
    n_a = osd.shape[3]
    p = theta0.shape[0]
    theta = theta0.copy()
    coef = theta / scale
    F = np.empty((n_a, p))
    mu = np.empty(n_a)
    cmu = np.empty(n_a)
    psi = np.empty(p)
    psi_n = np.empty(p)
    z = np.zeros(p)
    b = np.zeros(p)
    A = np.eye(p)
    r = np.zeros(p)
    a = a0
    n_singular = 0
    ri = 0
    # the first action and its psi
    _features_policy(osd, of, cx, cy, hidx[h], up, kinds, thr, scale, energy, coef, F, mu)
    acc = 0.0
    for u in range(n_a):
        acc += mu[u]
        cmu[u] = acc
    u_k = draw(cmu, uniforms[0] * acc)
    for f in range(p):
        s = 0.0
        for v in range(n_a):
            s += mu[v] * F[v, f]
        psi[f] = F[u_k, f] - s
    for k in range(1, steps + 1):
        # 1. move with the kernel
        idx = draw(cdf[h, u_k], uniforms[2 * k - 1])
        d = idx // cdf.shape[0]
        h = idx - d * cdf.shape[0]
        cx = (cx + dx[d]) % n_x
        cy = (cy + dy[d]) % n_y
        up = u_k
        g = R[cx, cy]
        # 2. next action under the current theta
        _features_policy(osd, of, cx, cy, hidx[h], up, kinds, thr, scale, energy, coef, F, mu)
        acc = 0.0
        for u in range(n_a):
            acc += mu[u]
            cmu[u] = acc
        u_n = draw(cmu, uniforms[2 * k] * acc)
        for f in range(p):
            s = 0.0
            for v in range(n_a):
                s += mu[v] * F[v, f]
            psi_n[f] = F[u_n, f] - s
        # 3. critic
        zeta = 1.0 / (k + 1.0)
        delta = g - a
        for f in range(p):
            z[f] = rho * z[f] + psi[f]
        for f in range(p):
            b[f] += zeta * (delta * z[f] - b[f])
            for j in range(p):
                A[f, j] += zeta * (z[f] * (psi_n[j] - psi[j]) - A[f, j])
        a += zeta * delta
        if _solve(A, b, r):
            nr = 0.0
            for f in range(p):
                r[f] = -r[f]
                nr += r[f] * r[f]
            nr = np.sqrt(nr)
            gam = 1.0 if nr <= D else D / nr
            eta = eta_first if k <= 1 else c / (k * np.log(k))
            if actor_code:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * psi_n[f]
                for f in range(p):
                    theta[f] += eta * gam * q * r[f]
            else:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * r[f]
                for f in range(p):
                    theta[f] += eta * gam * q * psi_n[f]
            for f in range(p):
                coef[f] = theta[f] / scale[f]
        else:
            n_singular += 1
        for f in range(p):
            psi[f] = psi_n[f]
        u_k = u_n
        if k % record_every == 0:
            trace[k // record_every - 1] = a
        ri = _record(ri, k, rec_k, rec_r, rec_theta, rec_a, r, theta, a)
    return theta, a, n_singular, r, A, b


@numba.njit(cache=True, nogil=True)
def run_published(osd, of, hidx, kinds, thr, scale, energy, R, cdf, dx, dy, theta0, a0,
                  cx, cy, h, up, uniforms, steps, rho, c, eta_first, D, actor_code, record_every, trace,
                  rec_k, rec_r, rec_theta, rec_a):
    """One run of the published variant (module docstring): theta, a, n_singular, r, A, b.

    A step whose old A cannot be inverted leaves r unusable: it is counted in n_singular and
    the next step makes no actor update.
    """
    n_x, n_y = R.shape
    n_a = osd.shape[3]
    p = theta0.shape[0]
    theta = theta0.copy()
    coef = theta / scale
    F = np.empty((n_a, p))
    mu = np.empty(n_a)
    cmu = np.empty(n_a)
    psi = np.empty(p)
    psi_n = np.empty(p)
    z = np.zeros(p)
    b = np.zeros(p)
    A = np.eye(p)
    r = np.zeros(p)
    r_new = np.zeros(p)
    r_ok = True
    a = a0
    n_singular = 0
    ri = 0
    u_k = _next_action(osd, of, hidx, kinds, thr, scale, energy, coef, cx, cy, h, up, uniforms[0],
                       F, mu, cmu, psi)
    for k in range(1, steps + 1):
        # 1. move with the kernel
        idx = draw(cdf[h, u_k], uniforms[2 * k - 1])
        d = idx // cdf.shape[0]
        h = idx - d * cdf.shape[0]
        cx = (cx + dx[d]) % n_x
        cy = (cy + dy[d]) % n_y
        up = u_k
        g = R[cx, cy]
        # 2. next action under the current theta
        u_n = _next_action(osd, of, hidx, kinds, thr, scale, energy, coef, cx, cy, h, up,
                           uniforms[2 * k], F, mu, cmu, psi_n)
        # 3. actor with the OLD r (r_0 = 0: no step until b has moved)
        if r_ok:
            nr = 0.0
            for f in range(p):
                nr += r[f] * r[f]
            nr = np.sqrt(nr)
            gam = 1.0 if nr <= D else D / nr
            eta = eta_first if k <= 1 else c / (k * np.log(k))
            if actor_code:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * psi_n[f]
                for f in range(p):
                    theta[f] -= eta * gam * q * r[f]
            else:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * r[f]
                for f in range(p):
                    theta[f] -= eta * gam * q * psi_n[f]
            for f in range(p):
                coef[f] = theta[f] / scale[f]
        # 4. critic: r' from the OLD A and b, then b and A with the OLD trace, then the trace
        r_ok = _solve(A, b, r_new)
        if r_ok:
            for f in range(p):
                r[f] = -r_new[f]
        else:
            n_singular += 1
        zeta = 1.0 / (k + 1.0)
        delta = g - a
        for f in range(p):
            b[f] += zeta * (delta * z[f] - b[f])
            for j in range(p):
                A[f, j] += zeta * (z[f] * (psi_n[j] - psi[j]) - A[f, j])
        for f in range(p):
            z[f] = rho * z[f] + psi[f]
        a += zeta * delta
        for f in range(p):
            psi[f] = psi_n[f]
        u_k = u_n
        if k % record_every == 0:
            trace[k // record_every - 1] = a
        ri = _record(ri, k, rec_k, rec_r, rec_theta, rec_a, r, theta, a)
    return theta, a, n_singular, r, A, b
