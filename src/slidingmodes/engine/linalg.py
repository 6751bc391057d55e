"""Small dense symmetric linear algebra for the compiled controller step (numba kernels).

The controller's matrices are tiny (n <= a few tens: the robot's nv, a level's k). LAPACK called
from numba costs microseconds of overhead per call on such sizes, and so do numpy array views
(every slice or reshape in compiled code takes and releases a reference count). These kernels
therefore work in place on one flat float64 buffer ``a``: a matrix is n x n, row-major, at an
offset (``oA``: entry (i, j) is ``a[oA + i * n + j]``), a vector is n contiguous entries. Nothing
is allocated. They are the building blocks of :mod:`.kernels`; ``tests/test_engine_step.py``
checks them against numpy/LAPACK.

* :func:`row_times` -- a row vector times a matrix (zeros of the row skipped).
* :func:`cholesky` -- A - s I = L L^T (lower L), failure reported instead of NaN.
* :func:`cholesky_solve`, :func:`cholesky_inverse` -- solves and the symmetric inverse from L.
* :func:`jacobi_eigh` -- eigenvalues (ascending) and orthonormal eigenvectors by cyclic Jacobi.
* :func:`tridiagonalize`, :func:`sturm_count`, :func:`reflect`, :func:`tridiagonal_solve` --
  A = Q T Q^T by Householder reflections, the number of eigenvalues below a threshold by a
  Sturm sequence (Sylvester's law of inertia), and solves with A or the damped (A^2 + mu^2 I)
  through T, without eigenvectors; :func:`count_below` combines the first two.
"""

from __future__ import annotations

import math

from numba import njit

from .jit_options import CALLEE
from .memory import ld, st

#: cyclic Jacobi stops when the off-diagonal mass is below this fraction of the diagonal's
JACOBI_TOL = 1e-32
#: sweeps after which Jacobi gives up (it converges quadratically: 6-8 sweeps for n = 7)
JACOBI_SWEEPS = 60


@njit(cache=True, error_model="numpy", inline="always")
def row_times(a, orow, oM, n, oout):  # pragma: no cover - compiled
    """out = r M for the row r (n entries at ``orow``) and the n x n matrix M at ``oM``, into n
    entries at ``oout`` (not overlapping either): each entry summed over b in order in a
    register, the zero entries of r skipped (the Jacobians' structural zeros)."""
    for c in range(n):
        acc = 0.0
        for b in range(n):
            x = ld(a, orow + b)
            if x != 0.0:
                acc = acc + (x * ld(a, oM + b * n + c))
        st(a, oout + c, acc)


@njit(cache=True, error_model="numpy", **CALLEE)
def cholesky(a, oA, n, shift, oL):  # pragma: no cover - compiled
    """Factor A - shift I = L L^T for symmetric A (only entries (i, j), j <= i, are read).

    Writes L (lower triangle, zeros above) at ``oL`` (must not overlap A). Returns False,
    leaving L partly written, when a pivot is not positive (A - shift I not positive definite)
    or not finite.
    """
    for j in range(n):
        rj = oL + j * n
        s = ld(a, oA + j * n + j) - shift
        for k in range(j):
            s -= ld(a, rj + k) * ld(a, rj + k)
        if not (s > 0.0) or not math.isfinite(s):
            return False
        d = math.sqrt(s)
        st(a, rj + j, d)
        for i in range(j + 1, n):
            ri = oL + i * n
            t = ld(a, oA + i * n + j)
            for k in range(j):
                t -= ld(a, ri + k) * ld(a, rj + k)
            st(a, ri + j, t / d)
        for i in range(j + 1, n):
            st(a, rj + i, 0.0)
    return True


@njit(cache=True, error_model="numpy", **CALLEE)
def cholesky_solve(a, oL, n, ob, ox):  # pragma: no cover - compiled
    """x = (L L^T)^-1 b for the lower factor L at ``oL``; ``ox`` may equal ``ob``."""
    for i in range(n):
        ri = oL + i * n
        s = ld(a, ob + i)
        for k in range(i):
            s -= ld(a, ri + k) * ld(a, ox + k)
        st(a, ox + i, s / ld(a, ri + i))
    for i in range(n - 1, -1, -1):
        s = ld(a, ox + i)
        for k in range(i + 1, n):
            s -= ld(a, oL + k * n + i) * ld(a, ox + k)
        st(a, ox + i, s / ld(a, oL + i * n + i))


@njit(cache=True, error_model="numpy", **CALLEE)
def cholesky_inverse(a, oL, n, oW, oI):  # pragma: no cover - compiled
    """(L L^T)^-1, full symmetric, at ``oI``; ``oW`` (n x n) is scratch for L^-1."""
    for j in range(n):  # W = L^-1 (lower), column by column
        for i in range(j):
            st(a, oW + i * n + j, 0.0)
        st(a, oW + j * n + j, 1.0 / ld(a, oL + j * n + j))
        for i in range(j + 1, n):
            s = 0.0
            ri = oL + i * n
            for k in range(j, i):
                s -= ld(a, ri + k) * ld(a, oW + k * n + j)
            st(a, oW + i * n + j, s / ld(a, ri + i))
    for i in range(n):  # inverse = W^T W
        for j in range(i, n):
            s = 0.0
            for k in range(j, n):
                s += ld(a, oW + k * n + i) * ld(a, oW + k * n + j)
            st(a, oI + i * n + j, s)
            st(a, oI + j * n + i, s)


@njit(cache=True, error_model="numpy", **CALLEE)
def jacobi_eigh(a, oA, n, oW, ow, oV):  # pragma: no cover - compiled
    """Eigen-decomposition of symmetric A (fully read): A = V diag(w) V^T.

    Eigenvalues ascending at ``ow`` (n,), orthonormal eigenvectors as the columns of V (n x n)
    at ``oV``; ``oW`` (n x n) is scratch. Cyclic Jacobi rotations: eigenvalues to about machine
    precision relative to ||A||. Returns the number of sweeps (``JACOBI_SWEEPS`` + 1 if it did
    not converge, which does not happen for finite A).
    """
    for i in range(n * n):
        st(a, oW + i, ld(a, oA + i))
        st(a, oV + i, 0.0)
    for i in range(n):
        st(a, oV + i * n + i, 1.0)
    sweeps = JACOBI_SWEEPS + 1
    for sweep in range(JACOBI_SWEEPS):
        off = 0.0
        diag = 0.0
        for p in range(n):
            diag += ld(a, oW + p * n + p) * ld(a, oW + p * n + p)
            for q in range(p + 1, n):
                off += ld(a, oW + p * n + q) * ld(a, oW + p * n + q)
        if off <= JACOBI_TOL * diag or off == 0.0:
            sweeps = sweep
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = ld(a, oW + p * n + q)
                if apq == 0.0:
                    continue
                app = ld(a, oW + p * n + p)
                aqq = ld(a, oW + q * n + q)
                if abs(apq) * 1e18 < abs(app) and abs(apq) * 1e18 < abs(aqq):
                    st(a, oW + p * n + q, 0.0)  # below the rounding of both diagonal entries
                    st(a, oW + q * n + p, 0.0)
                    continue
                theta = (aqq - app) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # columns p, q
                    rk = oW + k * n
                    akp = ld(a, rk + p)
                    akq = ld(a, rk + q)
                    st(a, rk + p, c * akp - s * akq)
                    st(a, rk + q, s * akp + c * akq)
                rp = oW + p * n
                rq = oW + q * n
                for k in range(n):  # rows p, q
                    apk = ld(a, rp + k)
                    aqk = ld(a, rq + k)
                    st(a, rp + k, c * apk - s * aqk)
                    st(a, rq + k, s * apk + c * aqk)
                for k in range(n):
                    rk = oV + k * n
                    vkp = ld(a, rk + p)
                    vkq = ld(a, rk + q)
                    st(a, rk + p, c * vkp - s * vkq)
                    st(a, rk + q, s * vkp + c * vkq)
    for i in range(n):
        st(a, ow + i, ld(a, oW + i * n + i))
    for i in range(1, n):  # insertion sort, ascending, columns of V alongside
        j = i
        while j > 0 and ld(a, ow + j - 1) > ld(a, ow + j):
            tmp = ld(a, ow + j - 1)
            st(a, ow + j - 1, ld(a, ow + j))
            st(a, ow + j, tmp)
            for k in range(n):
                rk = oV + k * n
                tv = ld(a, rk + j - 1)
                st(a, rk + j - 1, ld(a, rk + j))
                st(a, rk + j, tv)
            j -= 1
    return sweeps


@njit(cache=True, error_model="numpy", **CALLEE)
def tridiagonalize(a, oA, n, oW, od, oe, ob):  # pragma: no cover - compiled
    """Householder reduction A = Q T Q^T of symmetric A (fully read), Q = H_0 H_1 ... H_{n-3}.

    T: diagonal at ``od`` (n), off-diagonal at ``oe`` (n - 1 used). The reflectors
    H_k = I - b_k v_k v_k^T are kept for :func:`reflect`: v_k in column k of the scratch matrix
    at ``oW`` (n x n) below the subdiagonal, b_k at ``ob`` (n; 0 for an identity reflector).
    Backward stable. ``oW`` may be ``oA`` (A is then overwritten).
    """
    if oW != oA:
        for i in range(n * n):
            st(a, oW + i, ld(a, oA + i))
    for k in range(n):
        st(a, ob + k, 0.0)
    for k in range(n - 2):
        nrm2 = 0.0
        for i in range(k + 1, n):
            nrm2 += ld(a, oW + i * n + k) * ld(a, oW + i * n + k)
        if nrm2 == 0.0:
            st(a, oe + k, 0.0)
            continue
        nrm = math.sqrt(nrm2)
        x0 = ld(a, oW + (k + 1) * n + k)
        alpha = -nrm if x0 >= 0.0 else nrm
        # v = x - alpha e_1, kept in column k below the diagonal
        st(a, oW + (k + 1) * n + k, x0 - alpha)
        vtv = nrm2 - x0 * x0 + (x0 - alpha) * (x0 - alpha)
        beta = 2.0 / vtv
        st(a, ob + k, beta)
        for i in range(k + 1, n):  # p = beta W_sub v, kept in d[k+1:]
            s = 0.0
            ri = oW + i * n
            for j in range(k + 1, n):
                s += ld(a, ri + j) * ld(a, oW + j * n + k)
            st(a, od + i, beta * s)
        kk = 0.0
        for i in range(k + 1, n):
            kk += ld(a, od + i) * ld(a, oW + i * n + k)
        kk *= 0.5 * beta
        for i in range(k + 1, n):  # w = p - K v
            st(a, od + i, ld(a, od + i) - (kk * ld(a, oW + i * n + k)))
        for i in range(k + 1, n):  # W_sub -= v w^T + w v^T
            vi = ld(a, oW + i * n + k)
            wi = ld(a, od + i)
            ri = oW + i * n
            for j in range(k + 1, n):
                st(a, ri + j, ld(a, ri + j) - (vi * ld(a, od + j) + wi * ld(a, oW + j * n + k)))
        st(a, oe + k, alpha)
    for k in range(n):
        st(a, od + k, ld(a, oW + k * n + k))
    if n >= 2:
        st(a, oe + n - 2, ld(a, oW + (n - 1) * n + n - 2))


@njit(cache=True, error_model="numpy", **CALLEE)
def sturm_count(a, od, oe, n, x):  # pragma: no cover - compiled
    """Number of eigenvalues < x of the symmetric tridiagonal T (diagonal od, off-diagonal oe):
    the negative pivots of T - x I = L D L^T (Sylvester's law of inertia)."""
    count = 0
    q = ld(a, od) - x
    if q < 0.0:
        count += 1
    for i in range(1, n):
        if q == 0.0:
            q = 1e-300
        q = ld(a, od + i) - x - ld(a, oe + i - 1) * ld(a, oe + i - 1) / q
        if q < 0.0:
            count += 1
    return count


@njit(cache=True, error_model="numpy", **CALLEE)
def reflect(a, oW, n, ob, ox, transpose):  # pragma: no cover - compiled
    """x <- Q^T x (``transpose``) or Q x, with the reflectors of :func:`tridiagonalize`."""
    for step in range(n - 2):
        k = step if transpose else n - 3 - step
        beta = ld(a, ob + k)
        if beta == 0.0:
            continue
        s = 0.0
        for i in range(k + 1, n):
            s += ld(a, oW + i * n + k) * ld(a, ox + i)
        s *= beta
        for i in range(k + 1, n):
            st(a, ox + i, ld(a, ox + i) - (s * ld(a, oW + i * n + k)))


@njit(cache=True, error_model="numpy", **CALLEE)
def tridiagonal_solve(a, od, oe, n, mu, oz, oy, ol):  # pragma: no cover - compiled
    """y = T^-1 z (``mu`` = 0, T positive definite) or the damped y = (T^2 + mu^2 I)^-1 T z.

    T tridiagonal (od, oe). The damped solution is computed without squaring T:
    (T^2 + mu^2 I)^-1 T = Re (T - i mu I)^-1, one complex tridiagonal elimination whose
    condition number is |s|_max / mu (the Hermitian part of i (T - i mu I) is mu I > 0, so no
    pivoting is needed). ``ol``: 3 n scratch; ``oy`` may not overlap ``oz``. Returns False if a
    pivot vanishes (then y is not meaningful).
    """
    l0 = ol
    l1 = ol + n
    l2 = ol + 2 * n
    if mu == 0.0:  # T = L D L^T, L unit lower bidiagonal (l1), D at l0
        for i in range(n):
            di = ld(a, od + i)
            if i > 0:
                m = ld(a, oe + i - 1) / ld(a, l0 + i - 1)
                st(a, l1 + i, m)
                di -= m * ld(a, oe + i - 1)
            if not (di > 0.0):
                return False
            st(a, l0 + i, di)
        for i in range(n):
            yi = ld(a, oz + i)
            if i > 0:
                yi -= ld(a, l1 + i) * ld(a, oy + i - 1)
            st(a, oy + i, yi)
        for i in range(n):
            st(a, oy + i, ld(a, oy + i) / (ld(a, l0 + i)))
        for i in range(n - 2, -1, -1):
            st(a, oy + i, ld(a, oy + i) - (ld(a, l1 + i + 1) * ld(a, oy + i + 1)))
        return True
    # (T - i mu) x = z: reciprocal pivots (l0 + i l1), right-hand side and x (oy + i l2)
    rp = 1.0 / complex(ld(a, od), -mu)
    st(a, l0, rp.real)
    st(a, l1, rp.imag)
    st(a, oy, ld(a, oz))
    st(a, l2, 0.0)
    for i in range(1, n):
        e = ld(a, oe + i - 1)
        m = e * complex(ld(a, l0 + i - 1), ld(a, l1 + i - 1))
        piv = complex(ld(a, od + i), -mu) - m * e
        if piv == 0:
            return False
        rp = 1.0 / piv
        st(a, l0 + i, rp.real)
        st(a, l1 + i, rp.imag)
        rhs = ld(a, oz + i) - m * complex(ld(a, oy + i - 1), ld(a, l2 + i - 1))
        st(a, oy + i, rhs.real)
        st(a, l2 + i, rhs.imag)
    for i in range(n - 1, -1, -1):
        x = complex(ld(a, oy + i), ld(a, l2 + i))
        if i < n - 1:
            x -= ld(a, oe + i) * complex(ld(a, oy + i + 1), ld(a, l2 + i + 1))
        x *= complex(ld(a, l0 + i), ld(a, l1 + i))
        st(a, oy + i, x.real)
        st(a, l2 + i, x.imag)
    return True


@njit(cache=True, error_model="numpy", **CALLEE)
def count_below(a, oA, n, x, oW, od, oe, ob):  # pragma: no cover - compiled
    """Number of eigenvalues of symmetric A (fully read) that are < x (:func:`tridiagonalize`
    then :func:`sturm_count`; scratch W n x n, d, e, b n each)."""
    tridiagonalize(a, oA, n, oW, od, oe, ob)
    return sturm_count(a, od, oe, n, x)
