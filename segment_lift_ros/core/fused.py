"""numpy's small matrix products, entry by entry, in the order its BLAS computes them.

The loop's small linear algebra (the displacement filter's 3 x 3 covariances, the ESO's 4 x 4
transition) ran as numpy matmuls, which call OpenBLAS (dgemm, dgemv). Its kernels form each
entry with fused multiply-adds (one rounding for a·b + c) in a fixed order, so a plain
``a0*b0 + a1*b1 + …`` differs from numpy's result in the last bit on most inputs. The compiled
kernels that replace those matmuls (numba, ``cache=True``) use the helpers below, which
reproduce the orders measured on the shipped OpenBLAS (Haswell kernels), entry for entry:

* dgemm, any m x k times k x n:  c_ij = fma(a_i,k−1, b_k−1,j, … fma(a_i0, b_0j, 0))
* dgemv, 4 x 4 times 4:          y_i = (a_i0 x_0 + a_i2 x_2) + (a_i1 x_1 + a_i3 x_3)
* dgemv, 4 x 3 times 3:          y_i = fma(a_i2, x_2, fma(a_i0, x_0, a_i1 x_1))
* ddot, 3 elements:              fma(a_2, x_2, fma(a_1, x_1, fma(a_0, x_0, 0)))

The batch arrays are then bit-identical to the matmul form's (``test/test_scalar_identity``
compares the gemm and gemv kernels with numpy on randomised inputs; it fails if a BLAS with
other kernels orders them differently, where the matmul form's numbers would change too).
The ddot order is ours: on an AMD EPYC with numpy 2.4.6 (OpenBLAS 0.3.31, its Zen kernels)
numpy sums three terms unfused, while gemm and gemv kept the orders above;
its test compares it with the FMA chain in exact arithmetic. ``constraints.txt`` pins the
numpy the tests passed with.
"""
from __future__ import annotations

from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a·b + c rounded once (IEEE fusedMultiplyAdd), float64."""
    signature = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, sig, args):
        return builder.fma(*args)
    return signature, codegen


@njit(cache=True, error_model='numpy')
def gemm(a, b, out, transpose_b):
    """out = a @ b (``transpose_b``: a @ bᵀ) for m x m a, b: the dgemm chain per entry."""
    m = a.shape[0]
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc = fma(a[i, k], b[j, k] if transpose_b else b[k, j], acc)
            out[i, j] = acc


@njit(cache=True, inline='always', error_model='numpy')
def gemv4(a, i, x0, x1, x2, x3):
    """Row i of a (4 x 4) @ [x0, x1, x2, x3], in dgemv's order."""
    return (a[i, 0] * x0 + a[i, 2] * x2) + (a[i, 1] * x1 + a[i, 3] * x3)


@njit(cache=True, inline='always', error_model='numpy')
def gemv3(a, i, x0, x1, x2):
    """Row i of a (4 x 3) @ [x0, x1, x2], in dgemv's order."""
    return fma(a[i, 2], x2, fma(a[i, 0], x0, a[i, 1] * x1))


@njit(cache=True, error_model='numpy')
def dot3(a0, a1, a2, x0, x1, x2):
    """[a0, a1, a2] · [x0, x1, x2] as the FMA chain fma(a2, x2, fma(a1, x1, fma(a0, x0, 0))),
    the order OpenBLAS's ddot had when the batch path was compiled; on an AMD EPYC numpy 2.4.6 (OpenBLAS
    0.3.31) sums unfused, so this order is ours now, tested against exact arithmetic
    (called from Python: floats in and out)."""
    return fma(a2, x2, fma(a1, x1, fma(a0, x0, 0.0)))
