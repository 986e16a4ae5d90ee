"""CasADi Functions called from numpy without conversions: a FunctionBuffer behind ``__call__``.

Calling a CasADi Function from Python converts every argument to a DM and every result back
(``DM.full`` goes through a Python list): tens of microseconds for a small law, and most of
the time for large mapped evaluations. :class:`FastFunction` binds numpy arrays to a
:meth:`casadi.Function.buffer` once; a call copies the arguments in, evaluates, and copies
the (densified) results out, or with ``nonzeros=True`` each result's structural nonzeros
(what a sparse-matrix library takes with the output's fixed sparsity). One instance is not
thread-safe (its arrays are shared).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["FastFunction"]


class FastFunction:
    """``fn`` evaluated through a buffer; results are dense numpy arrays of ``fn``'s shapes.

    Parameters
    ----------
    fn : casadi.Function
    nonzeros : bool, default False
        Return each output's structural nonzeros (column-major, as ``fn.sparsity_out(i)``
        orders them: ``get_ccs``) as a 1-D array instead of the dense matrix.
    """

    def __init__(self, fn, nonzeros=False):
        sparse = [fn.name_in(i) for i in range(fn.n_in()) if not fn.sparsity_in(i).is_dense()]
        if sparse:
            raise ValueError(f"{fn.name()}: FastFunction takes dense inputs only (sparse: {sparse})")
        if nonzeros or all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())):
            dense = fn  # the buffer is then a few microseconds to make (the wrapper below 0.5 ms)
        else:
            ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
            outs = fn.call(ins)
            dense = ca.Function(fn.name() + "_dense", ins, [ca.densify(o) for o in outs])
        self.fn = fn
        self._shapes = [(fn.nnz_out(i),) if nonzeros else (fn.size1_out(i), fn.size2_out(i))
                        for i in range(fn.n_out())]
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(int(np.prod(shape))) for shape in self._shapes]
        self._buffer, self._eval = dense.buffer()
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *args):
        """The results for ``args`` (numbers or arrays, column-major like CasADi), as a tuple
        of arrays shaped like ``fn``'s outputs (or of their nonzeros)."""
        for buf, a in zip(self._args, args):
            buf[:] = np.ravel(a, order="F")
        self._eval()
        return tuple(r.reshape(shape, order="F").copy() for r, shape in zip(self._res, self._shapes))

    def stats(self):
        """The statistics of the last call, for a Function that keeps them (``nlpsol``:
        iterations, return status); the buffer has its own memory, so ``fn.stats()`` does
        not see its calls."""
        return self._buffer.stats()
