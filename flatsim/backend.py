"""Array backends for the closed loop: the same control-law code runs on NumPy arrays or
on CasADi SX expressions.

Control laws are written over *columns*: every quantity is one column with one entry per
robot (a NumPy array ``(n,)``, or a CasADi ``SX`` of shape ``(n, 1)``). Generated maps are
called through :meth:`NumpyBackend.call` with lists of columns (vectors) or lists of
``[c1, c2]`` rows (flat jets), and return the same structure, so the laws never depend on
how a backend lays out its arrays.
"""

from __future__ import annotations

import numpy as np

from flatsim.model import numpy_functions

Column = np.ndarray


_NUMPY = numpy_functions()


class NumpyBackend:
    """Columns are NumPy arrays ``(n,)``; maps are the generated NumPy functions."""

    name = "numpy"
    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def zeros_like(c: Column) -> Column:
        return np.zeros_like(c)

    @staticmethod
    def gather(c: Column, index: np.ndarray) -> Column:
        return c[index]

    @staticmethod
    def full(n: int, value) -> Column:
        return np.full(n, value, dtype=float)

    @staticmethod
    def full_like(c: Column, value) -> Column:
        return np.full(np.shape(c), value, dtype=float)

    clip = staticmethod(np.clip)
    tanh = staticmethod(np.tanh)

    @staticmethod
    def positive(c: Column) -> Column:
        """1.0 where ``c > 0``, else 0.0."""
        return (np.asarray(c) > 0).astype(float)

    @staticmethod
    def concat(parts: list) -> Column:
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    @staticmethod
    def scatter(c: Column, index: np.ndarray, n: int) -> Column:
        """A column of length ``n``: ``c`` at ``index``, zero elsewhere."""
        out = np.zeros(n)
        out[index] = c[: len(index)]
        return out

    def call(self, name: str, *args):
        """Call generated ``name`` with column lists (vectors) or lists of row pairs (jets)."""
        arrays = [np.stack([np.stack(row, -1) for row in a], -2) if isinstance(a[0], list | tuple)
                  else np.stack(a, -1) for a in args]
        out = _NUMPY[name](*arrays)
        outs = out if isinstance(out, tuple) else (out,)
        res = []
        for o in outs:
            if o.ndim == 3:
                res.append([[o[..., k, 0], o[..., k, 1]] for k in range(o.shape[-2])])
            else:
                res.append([o[..., i] for i in range(o.shape[-1])])
        return res if isinstance(out, tuple) else res[0]


class CasadiBackend:
    """Columns are CasADi ``SX`` of shape ``(n, 1)``; maps are the generated CasADi Functions
    mapped over the robots of a column (``Function.map``)."""

    name = "casadi"

    def __init__(self) -> None:
        import casadi as ca

        from flatsim.model import casadi_functions

        self.ca = ca
        self.functions = casadi_functions()
        self._mapped: dict = {}
        self.cos, self.sin, self.sqrt = ca.cos, ca.sin, ca.sqrt

    def _col(self, c):
        ca = self.ca
        if isinstance(c, ca.SX):
            return c
        return ca.SX(ca.DM(np.asarray(c, dtype=float).reshape(-1, 1)))

    def zeros_like(self, c):
        return self.ca.SX.zeros(self._col(c).shape)

    def full_like(self, c, value):
        return self.ca.repmat(self.ca.SX(value), *self._col(c).shape)

    def clip(self, c, lo: float, hi: float):
        return self.ca.fmin(self.ca.fmax(c, lo), hi)

    def tanh(self, c):
        return self.ca.tanh(c)

    def positive(self, c):
        """1 where ``c > 0``, else 0."""
        return c > 0

    def gather(self, c, index: np.ndarray):
        return self._col(c)[[int(i) for i in index], :]

    def full(self, n: int, value):
        return self.ca.repmat(self._col(value) if not np.isscalar(value) else self.ca.SX(value), n, 1)

    def concat(self, parts: list):
        return self.ca.vertcat(*[self._col(p) for p in parts])

    def scatter(self, c, index: np.ndarray, n: int):
        """A column of length ``n``: ``c`` at ``index``, zero elsewhere (sparse selection)."""
        ca = self.ca
        c = self._col(c)
        select = ca.DM(n, c.size1())
        for j, i in enumerate(index):
            select[int(i), j] = 1.0
        return ca.mtimes(ca.SX(select), c)

    def _wrapped(self, name: str, jets: tuple[bool, ...], n: int):
        """``name`` with flat-jet inputs/outputs as row-major vectors, mapped over ``n``."""
        key = (name, jets, n)
        if key not in self._mapped:
            ca = self.ca
            f = self.functions[name]
            ins, call_args = [], []
            for i, is_jet in enumerate(jets):
                rows, cols = f.size_in(i)
                v = ca.SX.sym(f.name_in(i), rows * cols)
                ins.append(v)
                call_args.append(ca.reshape(v, cols, rows).T if is_jet else v)
            outs = f(*call_args)
            outs = outs if isinstance(outs, tuple) else (outs,)
            flat = [ca.reshape(o.T, o.numel(), 1) if o.size2() > 1 else o for o in outs]
            base = ca.Function(f"{name}_cols", ins, flat)
            # n == 1: the plain Function; calling it on SX inlines it (CSE and dead-code removal apply)
            self._mapped[key] = (base if n == 1 else base.map(n), [o.size1() for o in outs],
                                 [o.size2() for o in outs])
        return self._mapped[key]

    def call(self, name: str, *args):
        """As :meth:`NumpyBackend.call`, building CasADi expressions."""
        ca = self.ca
        jets = tuple(isinstance(a[0], list | tuple) for a in args)
        first = args[0][0][0] if jets[0] else args[0][0]
        n = self._col(first).size1()
        fn, out_rows, out_cols = self._wrapped(name, jets, n)
        mats = []
        for a, is_jet in zip(args, jets, strict=True):
            comps = [c for row in a for c in row] if is_jet else list(a)
            mats.append(ca.vertcat(*[self._col(c).T for c in comps]))
        outs = fn(*mats)
        outs = outs if isinstance(outs, tuple) else (outs,)
        res = []
        for o, r, c in zip(outs, out_rows, out_cols, strict=True):
            comps = [o[k, :].T for k in range(o.size1())]
            res.append([[comps[2 * k], comps[2 * k + 1]] for k in range(r)] if c == 2 else comps)
        return res if len(res) > 1 else res[0]
