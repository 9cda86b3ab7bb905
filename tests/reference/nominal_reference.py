"""From-scratch reference values of the nominal design (run once; the numbers are pinned in test_reference_values.py).

Independent of cwstab: only numpy and scipy.linalg.expm, written from the paper's formulation
(docs/control.md), with different algorithms from the library's where there is a choice:

* ZOH by the exponential of the augmented 3×3 matrix (the library: the same definition);
* the observer gain by Ackermann's formula (the library: scipy.signal.place_poles, method YT);
* the prediction matrices by simulating unit responses of the plant with its 10-sample delay
  sample by sample (the library: Markov parameters of the delay-chain realisation);
* the explicit gain by ``numpy.linalg.solve`` on H (the library: a Cholesky factor);
* the closed-loop matrix by applying one controller + plant step, written out again from the
  equations, to each basis vector of the loop state (the library: a block-structured assembly).

Nominal wing J = 6374.5 kg·m², K = 25489 N·m/rad, B = 3000 N·m·s/rad, Td = 1 s, Ts = 0.1 s,
observer poles (0.65, 0.7, 0.75), wind low-pass 0.3 s, Np = 30, q = 1 per mrad², r = 1 per
(100 N·m)², terminal weight 20. Run: ``python tests/reference/nominal_reference.py``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

J, K, B, TD, TS = 6374.5, 25489.0, 3000.0, 1.0, 0.1
POLES = (0.65, 0.7, 0.75)
ALPHA = TS / (0.3 + TS)
NP, Q, R, TERMINAL = 30, 1.0 / 1e-3**2, 1.0 / 100.0**2, 20.0
KD = round(TD / TS)


def zoh() -> tuple[np.ndarray, np.ndarray]:
    Mc = np.array([[0.0, 1.0, 0.0], [-K / J, -B / J, 1.0 / J], [0.0, 0.0, 0.0]])
    E = scipy.linalg.expm(Mc * TS)
    return E[:2, :2], E[:2, 2]


A, Bd = zoh()
Aa = np.block([[A, Bd[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
Ba = np.r_[Bd, 0.0]
Ca = np.array([1.0, 0.0, 0.0])


def ackermann() -> np.ndarray:
    coeffs = np.poly(POLES)
    phi = sum(c * np.linalg.matrix_power(Aa, 3 - i) for i, c in enumerate(coeffs))
    O = np.vstack([Ca, Ca @ Aa, Ca @ Aa @ Aa])
    return phi @ np.linalg.solve(O, np.array([0.0, 0.0, 1.0]))


def predict(x0: np.ndarray, past: np.ndarray, U: np.ndarray, w: float) -> np.ndarray:
    """y(k+KD+1 … k+KD+NP): past = τm(k−1 … k−KD); planned τm(k+j) = U_j − w; wind w from k on."""
    hist = list(past[::-1])  # τm(k−KD) … τm(k−1)
    hist += [U[j] - w for j in range(NP + KD)] if len(U) >= NP + KD else [u - w for u in U]
    hist += [-w] * (NP + KD + KD - len(hist))
    x = x0.copy()
    out = []
    for i in range(KD + NP):  # x(k+i+1) from τm(k+i−KD) = hist[i]
        x = A @ x + Bd * hist[i] + Bd * w
        if i + 1 >= KD + 1:
            out.append(x[0])
    return np.array(out)


def mpc() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    nz = 2 + KD
    zero_u = np.zeros(NP)
    Phi = np.zeros((NP, nz))
    for i in range(nz):
        z = np.zeros(nz)
        z[i] = 1.0
        Phi[:, i] = predict(z[:2], z[2:], zero_u, 0.0)
    G = np.column_stack([predict(np.zeros(2), np.zeros(KD), np.eye(NP)[j], 0.0) for j in range(NP)])
    gamma = predict(np.zeros(2), np.zeros(KD), zero_u, 1.0)
    Qc = np.full(NP, Q)
    Qc[-1] *= TERMINAL
    H = G.T @ np.diag(Qc) @ G + R * np.eye(NP)
    k_first = -np.linalg.solve(H, G.T @ np.diag(Qc))[0]
    return Phi, gamma, G, H, k_first


def loop_matrix(L: np.ndarray, Phi: np.ndarray, gamma: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Loop state s = (θ, θ', τm(k−1 … k−KD), x̂ (3), τf): one unsaturated step on each basis vector."""
    n = 2 + KD + 4

    def step(s: np.ndarray) -> np.ndarray:
        x, b, xh, tf = s[:2], s[2 : 2 + KD], s[2 + KD : 5 + KD], s[5 + KD]
        tf = tf + ALPHA * (xh[2] - tf)
        u = k @ (Phi[:, :2] @ xh[:2] + Phi[:, 2:] @ b + gamma * tf)
        tau = u - tf
        xh_next = Aa @ xh + Ba * b[KD - 1] + L * (x[0] - xh[0])
        x_next = A @ x + Bd * b[KD - 1]
        return np.r_[x_next, tau, b[:-1], xh_next, tf]

    return np.column_stack([step(e) for e in np.eye(n)])


def exact_ackermann() -> list[float]:
    """Ackermann's formula in exact rational arithmetic on the float64 A_a (no rounding but the final one)."""
    from fractions import Fraction as Fr

    A3 = [[Fr(float(v)) for v in row] for row in Aa]

    def mul(X: list[list[Fr]], Y: list[list[Fr]]) -> list[list[Fr]]:
        return [[sum((X[i][k] * Y[k][j] for k in range(3)), Fr(0)) for j in range(3)] for i in range(3)]

    eye = [[Fr(int(i == j)) for j in range(3)] for i in range(3)]
    p = [Fr(c) for c in POLES]
    # φ(A) = (A − p1 I)(A − p2 I)(A − p3 I)
    phi = eye
    for pi in p:
        phi = mul(phi, [[A3[i][j] - pi * eye[i][j] for j in range(3)] for i in range(3)])
    c = [Fr(1), Fr(0), Fr(0)]
    O = [c, [sum((c[k] * A3[k][j] for k in range(3)), Fr(0)) for j in range(3)]]
    O.append([sum((O[1][k] * A3[k][j] for k in range(3)), Fr(0)) for j in range(3)])

    # solve O q = e3 by Cramer's rule
    def det(Mx: list[list[Fr]]) -> Fr:
        a, b, cc = Mx
        return (a[0] * (b[1] * cc[2] - b[2] * cc[1]) - a[1] * (b[0] * cc[2] - b[2] * cc[0])
                + a[2] * (b[0] * cc[1] - b[1] * cc[0]))  # fmt: skip

    d = det(O)
    e3 = [Fr(0), Fr(0), Fr(1)]
    q = [det([[e3[i] if j == col else O[i][j] for j in range(3)] for i in range(3)]) / d for col in range(3)]
    return [float(sum((phi[i][k] * q[k] for k in range(3)), Fr(0))) for i in range(3)]


def exact_charpoly(M: np.ndarray) -> list[float]:
    """Characteristic polynomial coefficients (leading 1) of the float64 matrix M, exact (Faddeev–LeVerrier)."""
    from fractions import Fraction as Fr

    n = M.shape[0]
    A_ = [[Fr(float(v)) for v in row] for row in M]
    Mk = [[Fr(0)] * n for _ in range(n)]
    coeffs = [Fr(1)]
    for k in range(1, n + 1):
        # Mk = A (M_{k-1}) + c_{k-1} I
        prev = Mk
        Mk = [[sum((A_[i][m] * prev[m][j] for m in range(n) if prev[m][j]), Fr(0)) for j in range(n)] for i in range(n)]
        for i in range(n):
            Mk[i][i] += coeffs[-1]
        AM = [[sum((A_[i][m] * Mk[m][j] for m in range(n) if Mk[m][j]), Fr(0)) for j in range(n)] for i in range(n)]
        coeffs.append(-sum((AM[i][i] for i in range(n)), Fr(0)) / k)
    return [float(c) for c in coeffs]


if __name__ == "__main__":
    np.set_printoptions(precision=17, floatmode="unique", linewidth=110)
    L = np.array(exact_ackermann())
    Phi, gamma, G, H, k_first = mpc()
    M = loop_matrix(L, Phi, gamma, k_first)
    eig = np.linalg.eigvals(M)
    eig = eig[np.argsort(-np.abs(eig), kind="stable")]
    print("L =", repr(L.tolist()))
    print("K_FIRST =", repr(k_first.tolist()))
    print("H_DIAG =", repr(np.diag(H).tolist()))
    print("H_ROW0 =", repr(H[0].tolist()))
    print("H_SUM =", repr(float(H.sum())))
    print("EIG_DOMINANT =", repr([(float(z.real), float(z.imag)) for z in eig[:2]]))
    print("CHARPOLY =", repr(exact_charpoly(M)))
    print("L_FLOAT_ACKERMANN =", repr(ackermann().tolist()))
