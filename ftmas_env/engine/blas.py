"""numpy's own BLAS, called from the compiled kernels: a kernel's row products give numpy's bits.

numpy's stacked ``X[..., None, :] @ M`` (``linalg.rowwise_matmul``) makes one ``cblas_dgemv`` call per row and
``np.vecdot`` one ``cblas_ddot`` per pair of vectors, in the BLAS library numpy was built with. The kernels
call the same two functions of the same library with the same arguments, so their rows are the numpy rows bit
for bit, and a row costs what it costs numpy (about 45 ns for a 3 x 13 map), where numba's ``np.dot`` (which
calls SciPy's BLAS through a checking helper) costs twice that.

numpy's wheels ship OpenBLAS with 64-bit integers (``scipy_cblas_dgemv64_``); the two symbols are looked up in
numpy's extension module, whose dependencies include that library, and registered for the kernels' linker
under fixed names, so that the compiled kernels can be cached on disk. A numpy built against another BLAS
(conda's, Accelerate) has no such symbol: ``NUMPY_BLAS`` is then False and the kernels fall back to numba's
``np.dot``, whose last bits may differ from numpy's (the fused step's equality with the stage walk is then not
guaranteed; ``tests/test_pipeline.py`` checks it where the symbols exist).
"""

from __future__ import annotations

import ctypes

import llvmlite.binding as llvm
import numpy as np
from numba import types

from ftmas_env.engine.compiled import inline

_ROW_MAJOR, _COL_MAJOR, _TRANS = 101, 102, 112  # CblasRowMajor, CblasColMajor, CblasTrans


def _numpy_symbols() -> tuple[int, int] | None:
    """The addresses of numpy's (ILP64) cblas_dgemv and cblas_ddot, or None where numpy has no such BLAS."""
    from numpy._core import _multiarray_umath

    try:
        lib = ctypes.CDLL(_multiarray_umath.__file__)
    except OSError:
        return None
    for prefix in ("scipy_cblas_", "cblas_"):
        try:
            gemv, ddot = getattr(lib, f"{prefix}dgemv64_"), getattr(lib, f"{prefix}ddot64_")
        except AttributeError:
            continue
        return ctypes.cast(gemv, ctypes.c_void_p).value, ctypes.cast(ddot, ctypes.c_void_p).value
    return None


_SYMBOLS = _numpy_symbols()
#: whether the kernels call numpy's own BLAS (else numba's np.dot)
NUMPY_BLAS = _SYMBOLS is not None
if NUMPY_BLAS:
    llvm.add_symbol("ftmas_numpy_dgemv", _SYMBOLS[0])
    llvm.add_symbol("ftmas_numpy_ddot", _SYMBOLS[1])
_i32, _i64, _f8, _ptr = types.int32, types.int64, types.float64, types.intp
_dgemv = types.ExternalFunction("ftmas_numpy_dgemv", types.void(
    _i32, _i32, _i64, _i64, _f8, _ptr, _i64, _ptr, _i64, _f8, _ptr, _i64))
_ddot = types.ExternalFunction("ftmas_numpy_ddot", _f8(_i64, _ptr, _i64, _ptr, _i64))


@inline
def row_times(x, M, out):
    """out (k,) = x (j,) @ M (j, k), as numpy's matmul computes a row of ``rowwise_matmul``: for k = 1 a dot, for
    j = 1 the products, else one gemv whose arguments follow M's order (C or Fortran; numpy's ``gemv``). x and
    out contiguous, M C- or F-contiguous."""
    j, k = M.shape
    if k == 1:
        out[0] = dot(x, M.ravel())  # M contiguous: its column is
    elif j == 1:
        for c in range(k):
            out[c] = 0.0 + x[0] * M[0, c]
    elif not NUMPY_BLAS:
        np.dot(x, M, out)
    elif M.strides[1] == 8:  # C order: row-major, lda = the row stride
        _dgemv(_ROW_MAJOR, _TRANS, j, k, 1.0, M.ctypes.data, M.strides[0] // 8, x.ctypes.data, 1, 0.0,
               out.ctypes.data, 1)
    else:  # Fortran order: column-major, lda = the column stride
        _dgemv(_COL_MAJOR, _TRANS, j, k, 1.0, M.ctypes.data, M.strides[1] // 8, x.ctypes.data, 1, 0.0,
               out.ctypes.data, 1)


@inline
def strided_dot(n, x, x0, incx, y, y0, incy):
    """sum_r x[x0 + r incx] y[y0 + r incy] over r < n (x, y contiguous 1-D), as ``np.vecdot`` computes it:
    0.0 + cblas_ddot. For n = 1 that is 0.0 + x y exactly, without the call."""
    if n == 1:
        return 0.0 + x[x0] * y[y0]
    if NUMPY_BLAS:
        return 0.0 + _ddot(n, x.ctypes.data + 8 * x0, incx, y.ctypes.data + 8 * y0, incy)
    return 0.0 + np.dot(x[x0:x0 + (n - 1) * incx + 1:incx], y[y0:y0 + (n - 1) * incy + 1:incy])


@inline
def dot(x, y):
    """x (n,) . y (n,) as ``np.vecdot`` computes it (contiguous vectors)."""
    return strided_dot(x.shape[0], x, 0, 1, y, 0, 1)

