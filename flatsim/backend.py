"""Array backends for the closed loop: the same control-law code runs on NumPy arrays or
on CasADi SX expressions.

Control laws are written over *columns*: every quantity is one column with one entry per
robot (a NumPy array ``(n,)``, or a CasADi ``SX`` of shape ``(n, 1)``). Generated maps are
called through :meth:`Backend.call` with lists of columns (vectors) or lists of
``[c1, c2]`` rows (flat jets), and return the same structure, so the laws never depend on
how a backend lays out its arrays. :class:`Backend` is the protocol the laws are typed
against; :class:`NumpyBackend` and :class:`CasadiBackend` satisfy it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias, TypeGuard, cast

import numpy as np
import numpy.typing as npt

from flatsim.model import FloatArray, numpy_functions

if TYPE_CHECKING:
    import casadi as ca

#: a column of the NumPy backend: one float per robot, shape ``(n,)``
Column: TypeAlias = FloatArray
#: a CasADi ``SX`` expression of shape ``(n, 1)``. ``Any`` on purpose: the laws mix SX with
#: NumPy arrays and floats in arithmetic, which casadi's partial stubs cannot express.
CasadiExpr: TypeAlias = Any
#: a backend column: a NumPy array ``(n,)`` (:class:`NumpyBackend`) or a CasADi ``SX``
#: ``(n, 1)`` (:class:`CasadiBackend`); the control laws are written over this type
Col: TypeAlias = "FloatArray | CasadiExpr"
#: columns of a vector argument or output, e.g. ``[x, y, theta, v]``
Cols: TypeAlias = list[Col]
#: rows ``[c1, c2]`` of a flat jet (``F, F', F'', ...``), each entry a column
Rows: TypeAlias = list[list[Col]]
#: one argument of :meth:`Backend.call`: a vector (columns) or a jet (rows of column pairs)
CallArg: TypeAlias = "Sequence[Col] | Sequence[Sequence[Col]]"
#: what :meth:`Backend.call` returns: the columns (vector output) or rows (jet output) of a
#: single-output map, or a list of those for a map with several outputs; which one is fixed
#: by the generated map's signature, not by a type, so the entries are ``Any``
CallResult: TypeAlias = list[Any]
#: robot indices into a column (``gather``, ``scatter``)
Index: TypeAlias = npt.NDArray[np.intp]


class Backend(Protocol):
    """What the control laws need of an array backend (:class:`NumpyBackend`, :class:`CasadiBackend`).

    Every quantity is a :data:`Col`; generated maps are called by name through :meth:`call`.
    """

    name: str

    def cos(self, c: Col, /) -> Col: ...

    def sin(self, c: Col, /) -> Col: ...

    def sqrt(self, c: Col, /) -> Col: ...

    def zeros_like(self, c: Col, /) -> Col: ...

    def full_like(self, c: Col, value: float, /) -> Col: ...

    def full(self, n: int, value: float | Col, /) -> Col: ...

    def clip(self, c: Col, lo: float, hi: float, /) -> Col: ...

    def tanh(self, c: Col, /) -> Col: ...

    def positive(self, c: Col, /) -> Col: ...

    def gather(self, c: Col, index: Index, /) -> Col: ...

    def concat(self, parts: Sequence[Col], /) -> Col: ...

    def scatter(self, c: Col, index: Index, n: int, /) -> Col: ...

    def call(self, name: str, /, *args: CallArg) -> CallResult: ...


def _is_jet(a: CallArg) -> TypeGuard[Sequence[Sequence[Col]]]:
    """Whether an argument of :meth:`Backend.call` is a jet (rows of column pairs), not a vector."""
    return isinstance(a[0], list | tuple)


_NUMPY = numpy_functions()


class NumpyBackend:
    """Columns are NumPy arrays ``(n,)``; maps are the generated NumPy functions."""

    name = "numpy"

    @staticmethod
    def cos(c: Column) -> Column:
        return np.cos(c)

    @staticmethod
    def sin(c: Column) -> Column:
        return np.sin(c)

    @staticmethod
    def sqrt(c: Column) -> Column:
        return np.sqrt(c)

    @staticmethod
    def zeros_like(c: Column) -> Column:
        return np.zeros_like(c)

    @staticmethod
    def gather(c: Column, index: Index) -> Column:
        out: Column = c[index]
        return out

    @staticmethod
    def full(n: int, value: float | Column) -> Column:
        return np.full(n, value, dtype=float)

    @staticmethod
    def full_like(c: Column, value: float) -> Column:
        return np.full(np.shape(c), value, dtype=float)

    @staticmethod
    def clip(c: Column, lo: float, hi: float) -> Column:
        return np.clip(c, lo, hi)

    @staticmethod
    def tanh(c: Column) -> Column:
        return np.tanh(c)

    @staticmethod
    def positive(c: Column) -> Column:
        """1.0 where ``c > 0``, else 0.0."""
        return (np.asarray(c) > 0).astype(float)

    @staticmethod
    def concat(parts: Sequence[Column]) -> Column:
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    @staticmethod
    def scatter(c: Column, index: Index, n: int) -> Column:
        """A column of length ``n``: ``c`` at ``index``, zero elsewhere."""
        out = np.zeros(n)
        out[index] = c[: len(index)]
        return out

    def call(self, name: str, *args: CallArg) -> CallResult:
        """Call generated ``name`` with column lists (vectors) or lists of row pairs (jets)."""
        arrays = [np.stack([np.stack(row, -1) for row in a], -2) if _is_jet(a) else np.stack(a, -1) for a in args]
        out = _NUMPY[name](*arrays)
        outs = out if isinstance(out, tuple) else (out,)
        res: list[Cols | Rows] = []
        for o in outs:
            if o.ndim == 3:
                res.append([[o[..., k, 0], o[..., k, 1]] for k in range(o.shape[-2])])
            else:
                res.append([o[..., i] for i in range(o.shape[-1])])
        return res if isinstance(out, tuple) else res[0]


#: a generated map wrapped for columns: the (mapped) Function, output rows, output columns
_Mapped: TypeAlias = "tuple[ca.Function, list[int], list[int]]"


class CasadiBackend:
    """Columns are CasADi ``SX`` of shape ``(n, 1)``; maps are the generated CasADi Functions
    mapped over the robots of a column (``Function.map``)."""

    name = "casadi"

    def __init__(self) -> None:
        import casadi as ca

        from flatsim.model import casadi_functions

        self.ca = ca
        self.functions = casadi_functions()
        self._mapped: dict[tuple[str, tuple[bool, ...], int], _Mapped] = {}
        self.cos, self.sin, self.sqrt = ca.cos, ca.sin, ca.sqrt

    def _col(self, c: Col | float) -> CasadiExpr:
        ca = self.ca
        if isinstance(c, ca.SX):
            return c
        return ca.SX(ca.DM(np.asarray(c, dtype=float).reshape(-1, 1)))

    def zeros_like(self, c: Col) -> CasadiExpr:
        return self.ca.SX.zeros(self._col(c).shape)

    def full_like(self, c: Col, value: float) -> CasadiExpr:
        return self.ca.repmat(self.ca.SX(value), *self._col(c).shape)

    def clip(self, c: Col, lo: float, hi: float) -> CasadiExpr:
        return self.ca.fmin(self.ca.fmax(c, lo), hi)

    def tanh(self, c: Col) -> CasadiExpr:
        return self.ca.tanh(c)

    def positive(self, c: Col) -> CasadiExpr:
        """1 where ``c > 0``, else 0."""
        return c > 0

    def gather(self, c: Col, index: Index) -> CasadiExpr:
        return self._col(c)[[int(i) for i in index], :]

    def full(self, n: int, value: float | Col) -> CasadiExpr:
        # np.isscalar narrows to NumPy's scalar union, which casadi's SX stub does not accept
        return self.ca.repmat(self._col(value) if not np.isscalar(value) else self.ca.SX(cast(float, value)), n, 1)

    def concat(self, parts: Sequence[Col]) -> CasadiExpr:
        return self.ca.vertcat(*[self._col(p) for p in parts])

    def scatter(self, c: Col, index: Index, n: int) -> CasadiExpr:
        """A column of length ``n``: ``c`` at ``index``, zero elsewhere (sparse selection)."""
        ca = self.ca
        c = self._col(c)
        select = ca.DM(n, c.size1())
        for j, i in enumerate(index):
            select[int(i), j] = 1.0
        return ca.mtimes(ca.SX(select), c)

    def _wrapped(self, name: str, jets: tuple[bool, ...], n: int) -> _Mapped:
        """``name`` with flat-jet inputs/outputs as row-major vectors, mapped over ``n``."""
        key = (name, jets, n)
        if key not in self._mapped:
            ca = self.ca
            f = self.functions[name]
            ins: list[CasadiExpr] = []
            call_args: list[CasadiExpr] = []
            for i, is_jet in enumerate(jets):
                rows, cols = f.size_in(i)
                v = ca.SX.sym(f.name_in(i), rows * cols)
                ins.append(v)
                call_args.append(ca.reshape(v, cols, rows).T if is_jet else v)
            # SX in, SX out (casadi's stub types a Function call as returning DM)
            called: CasadiExpr = f(*call_args)
            outs: tuple[CasadiExpr, ...] = called if isinstance(called, tuple) else (called,)
            flat = [ca.reshape(o.T, o.numel(), 1) if o.size2() > 1 else o for o in outs]
            base = ca.Function(f"{name}_cols", ins, flat)
            # n == 1: the plain Function; calling it on SX inlines it (CSE and dead-code removal apply)
            self._mapped[key] = (base if n == 1 else base.map(n), [o.size1() for o in outs],
                                 [o.size2() for o in outs])
        return self._mapped[key]

    def call(self, name: str, *args: CallArg) -> CallResult:
        """As :meth:`NumpyBackend.call`, building CasADi expressions."""
        ca = self.ca
        jets = tuple(_is_jet(a) for a in args)
        first = args[0][0][0] if jets[0] else args[0][0]
        n = self._col(first).size1()
        fn, out_rows, out_cols = self._wrapped(name, jets, n)
        mats = []
        for a, is_jet in zip(args, jets, strict=True):
            comps = [c for row in a for c in row] if is_jet else list(a)
            mats.append(ca.vertcat(*[self._col(c).T for c in comps]))
        outs = fn(*mats)
        outs = outs if isinstance(outs, tuple) else (outs,)
        res: list[Cols | Rows] = []
        for o, r, c in zip(outs, out_rows, out_cols, strict=True):
            comps = [o[k, :].T for k in range(o.size1())]
            res.append([[comps[2 * k], comps[2 * k + 1]] for k in range(r)] if c == 2 else comps)
        return res if len(res) > 1 else res[0]
