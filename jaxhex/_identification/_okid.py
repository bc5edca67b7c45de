"""Markov parameters of a forced record: Observer/Kalman filter identification (OKID;
J.-N. Juang, M. Phan, L. G. Horta and R. W. Longman, "Identification of
observer/Kalman filter Markov parameters: theory and experiments", Journal of Guidance,
Control, and Dynamics 16(2), 1993).

With `v_k = [u_k; y_k]`, the outputs of a linear system with an asymptotically stable
observer are, to a truncation error that decays like the observer's `Ā^p`,

    y_k = D u_k + Σ_{i=1..p} (Ȳ_i⁽¹⁾ u_{k−i} + Q_i y_{k−i}),

a linear least-squares problem for `D, Ȳ_i⁽¹⁾, Q_i`; the system's Markov parameters
`Y_k = C A^{k−1} B` follow by `Y_k = Ȳ_k⁽¹⁾ + Σ_{i=1..min(k,p)} Q_i Y_{k−i}` (`Y_0 = D`,
`Ȳ_k⁽¹⁾ = 0` for `k > p`) and go to ERA as a free decay's samples do.
"""

from __future__ import annotations

import numpy as np


def observer_markov(u: np.ndarray, y: np.ndarray, p: int, count: int) -> np.ndarray:
    """Markov parameters `Y_1 … Y_count` `(count, m, r)` of the system from inputs `u`
    `(n, r)` to outputs `y` `(n, m)` sampled together, with an observer of order `p`
    (samples; `p m` at least the state dimension)."""
    n, r = u.shape
    m = y.shape[1]
    v = np.hstack([u, y])
    # Regressors of sample k: u_k, then v_{k−1} … v_{k−p}.
    cols = [u[p:]] + [v[p - i : n - i] for i in range(1, p + 1)]
    phi = np.hstack(cols)
    coef, *_ = np.linalg.lstsq(phi, y[p:], rcond=None)
    coef = coef.T  # (m, r + p (r + m))
    d = coef[:, :r]
    blocks = coef[:, r:].reshape(m, p, r + m)
    y1 = np.transpose(blocks[:, :, :r], (1, 0, 2))  # Ȳ_i⁽¹⁾, (p, m, r)
    q = np.transpose(blocks[:, :, r:], (1, 0, 2))  # Q_i, (p, m, m)
    markov = np.zeros((count + 1, m, r))
    markov[0] = d
    for k in range(1, count + 1):
        acc = y1[k - 1].copy() if k <= p else np.zeros((m, r))
        for i in range(1, min(k, p) + 1):
            acc += q[i - 1] @ markov[k - i]
        markov[k] = acc
    return markov[1:]
