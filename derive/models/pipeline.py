"""The derivation run on any :class:`~derive.models.spec.ModelSpec`: model, proof, maps.

From a spec this module derives

- ``S(q)`` with ``q' = S(q) nu`` by solving the constraints together with the
  quasi-velocity definitions (dissertation eq 9), and checks ``A S = 0`` (eq 10);
- the state equation ``x' = f(x, u)`` (eqs 20-24 at the kinematic level, eq 37);
- the proof of the user-stated flat parametrisation (eq 34: every residual
  ``d/dt x(F) - f(x(F), u(F))`` and ``h(x(F)) - F`` identically zero);
- the tracking (decoupling) maps: the flat output differentiated along the extended system
  until the tracking inputs appear (eq 38), its relative degree ``r``, the decoupling
  inverse (eqs 51-52) and both round trips between the tracking state and the flat jet;

and refuses to emit code (:class:`SpecError`, naming the model and the residual) when any
residual is not identically zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive.models.spec import ModelSpec
from derive.symbols import F, d_dt, flat_jet_derivatives

FLAT_JET = flat_jet_derivatives(F)
#: regularisation speed of the decoupling inverse (as in derive.flatness)
EPS = sp.Symbol("epsilon", positive=True)


class SpecError(ValueError):
    """A spec whose stated parametrisation (or structure) the derivation cannot prove."""


def _cancel(expr: sp.Expr) -> sp.Expr:
    """A cheap canonical form: trigonometric functions of sums expanded, fractions cancelled."""
    return sp.cancel(sp.expand_trig(expr))


def _pythagoras(expr: sp.Expr, tangents: bool = False) -> sp.Expr:
    """``expr`` with ``sin^2 = 1 - cos^2`` applied to every integer power of a sine.

    ``sin(a)**n`` becomes ``sin(a)**(n mod 2) * (1 - cos(a)**2)**(n // 2)`` for ``n >= 2``
    (its reciprocal for ``n <= -2``) and, with ``tangents``, ``tan(a)`` becomes
    ``sin(a) / cos(a)``: exact identities, after which :func:`sympy.cancel` sees
    ``sin^2 + cos^2 = 1`` as polynomial arithmetic (it treats ``sin(a)`` and ``cos(a)`` as
    independent generators, so it cannot use the identity by itself).
    """
    if tangents:
        expr = expr.replace(sp.tan, lambda a: sp.sin(a) / sp.cos(a))

    def sine_power(e: sp.Expr) -> bool:
        return bool(e.is_Pow and isinstance(e.base, sp.sin) and e.exp.is_Integer and abs(e.exp) >= 2)

    def rewrite(p: sp.Pow) -> sp.Expr:
        n = abs(int(p.exp))
        power = p.base ** (n % 2) * (1 - sp.cos(p.base.args[0]) ** 2) ** (n // 2)
        return power if p.exp > 0 else 1 / power

    return expr.replace(sine_power, rewrite)


def _tidy(expr: sp.Expr) -> sp.Expr:
    """The form that is emitted: :func:`_cancel`, then ``trigsimp``.

    ``trigsimp`` (SymPy's ``futrig``) costs in the size of its input, so it is given the
    cancelled form after :func:`_pythagoras` (``sin^2 + cos^2`` collected, which shrinks e.g.
    the trailer's null-space entries from ~60 operations to ~4); for every current spec this
    gives the same expressions as ``trigsimp`` of the cancelled form itself (``generated/`` is
    byte-identical), at a third to a half of the cost.
    """
    e = _cancel(expr)
    if not e.has(sp.sin, sp.cos, sp.tan):
        return e
    return sp.trigsimp(sp.cancel(_pythagoras(e)))


def _zero(expr: sp.Expr) -> bool:
    """Whether ``expr`` is identically zero: exact rewritings, cheapest first, then
    :func:`sympy.simplify` for what they leave.

    ``expand``; then trigonometric functions of sums expanded and fractions cancelled; then
    ``tan = sin / cos`` and ``sin^2 = 1 - cos^2`` (:func:`_pythagoras`) and cancelled again,
    which proves every residual of the current specs that the second pass leaves (each is
    zero by ``sin^2 + cos^2 = 1``, often under a square root); only if all three leave a
    nonzero expression is ``simplify`` asked. Each pass is an identity, so a zero from any
    of them is a proof.
    """
    e = sp.expand(expr)
    if e == 0:
        return True
    e = sp.cancel(sp.expand_trig(e))
    if e == 0:
        return True
    if e.has(sp.sin, sp.cos, sp.tan) and sp.cancel(_pythagoras(e, tangents=True)) == 0:
        return True
    return sp.simplify(e) == 0


def _nonzero(expr: sp.Expr) -> bool:
    """Whether ``expr`` is not identically zero: nonzero at one generic point (sound), else symbolic."""
    point = {s: sp.Rational(3 + 2 * k, 7 + k) for k, s in enumerate(sorted(expr.free_symbols, key=str))}
    value = complex(sp.N(expr.subs(point), 30))
    return abs(value) > 1e-12 or not _zero(expr)


def _check(spec: ModelSpec, what: str, exprs) -> None:
    for i, e in enumerate(exprs):
        if not _zero(e):
            raise SpecError(f"model {spec.name}: {what} [{i}] is not identically zero: {sp.simplify(e)}")


def rows(k: int) -> sp.Matrix:
    """The flat jet rows ``0..k-1`` as a ``k x 2`` matrix."""
    return sp.Matrix([list(F[i]) for i in range(k)])


@dataclass(frozen=True)
class Derived:
    """Everything the pipeline derives from one spec (all SymPy matrices)."""

    spec: ModelSpec
    null_space: sp.Matrix
    dynamics: sp.Matrix
    tracking_dynamics: sp.Matrix
    jet: sp.Matrix  # flat output derivatives 0..r-1 in the tracking state
    drift: sp.Matrix  # F^(r) = drift + gain * mu
    gain: sp.Matrix
    decouple: sp.Matrix  # mu(xi, w), 1/speed regularised with epsilon
    relative_degree: int
    proofs: tuple[str, ...]


def null_space(spec: ModelSpec) -> sp.Matrix:
    """``S(q)``: ``q' = S nu`` from ``A q' = 0`` and ``nu = Phi q'`` (eq 9).

    ``q' = [A; Phi]^-1 [0; nu]``, so ``S`` is the last ``len(nu)`` columns of the inverse,
    ``adj([A; Phi]) / det([A; Phi])`` (trigonometric functions of sums expanded first, so the
    cofactors are polynomials in the sines and cosines of the coordinates): the same ``S`` as
    solving for ``q'`` and differentiating by ``nu``, in a third of the time of that route.
    """
    phi = sp.Matrix([list(r) for _, r in spec.quasi])
    stacked = sp.Matrix.vstack(spec.constraints, phi).applyfunc(lambda e: sp.expand(sp.expand_trig(e)))
    det = stacked.det() if stacked.shape[0] == stacked.shape[1] else sp.Integer(0)
    if not _nonzero(det):
        raise SpecError(f"model {spec.name}: constraints and quasi-velocities do not determine q' "
                        f"([A; Phi] is {stacked.shape[0]} x {stacked.shape[1]} or singular)")
    return (stacked.adjugate()[:, spec.constraints.shape[0]:] / det).applyfunc(_tidy)


def state_equation(spec: ModelSpec, S: sp.Matrix) -> sp.Matrix:
    """``x' = f(x, u)``: ``q' = S nu`` then the integrated quasi-velocities' rates (eq 37)."""
    nu = sp.Matrix([s for s, _ in spec.quasi])
    rates = {**dict(zip(spec.coordinates, (S * nu).applyfunc(_tidy), strict=True)), **dict(spec.integrated)}
    if sorted(map(str, rates)) != sorted(map(str, spec.state)) or len(spec.state) != len(rates):
        raise SpecError(f"model {spec.name}: state_order must be a permutation of the coordinates and the "
                        "integrated quasi-velocities")
    return sp.Matrix([rates[s] for s in spec.state])


def _regularise(expr: sp.Expr, speed: sp.Symbol) -> sp.Expr:
    """Every ``speed^-n`` replaced by ``(speed / (speed^2 + epsilon^2))^n`` (bounded at rest)."""

    def inverse(e: sp.Expr) -> bool:
        return bool(e.is_Pow and e.base == speed and e.exp.is_negative)

    return expr.replace(inverse, lambda p: (speed / (speed**2 + EPS**2)) ** (-p.exp))


@cache
def derive(spec: ModelSpec) -> Derived:
    """Derive and prove one spec; raises :class:`SpecError` naming the failing residual."""
    consts = spec.param_symbols
    S = null_space(spec)
    _check(spec, "constraint residual A(q) S(q)", spec.constraints * S)
    f = state_equation(spec, S)
    x, u = sp.Matrix(spec.state), sp.Matrix(spec.inputs)
    K = spec.flat_order
    xs, us = sp.Matrix(spec.flat_state), sp.Matrix(spec.flat_input)
    if xs.shape[0] != x.shape[0] or us.shape[0] != u.shape[0]:
        raise SpecError(f"model {spec.name}: flat_state has {xs.shape[0]} entries for {x.shape[0]} states, "
                        f"flat_input {us.shape[0]} for {u.shape[0]} inputs")
    allowed = {s for k in range(K + 1) for s in F[k]} | set(consts)
    for e in [*xs, *us]:
        extra = e.free_symbols - allowed
        if extra:
            raise SpecError(f"model {spec.name}: flat parametrisation uses {sorted(map(str, extra))} "
                            f"beyond the flat jet rows 0..{K} and the parameters")
    on_flat = dict(zip([*x, *u], [*xs, *us], strict=True))
    fx = f.subs(on_flat, simultaneous=True)
    dxs = d_dt(xs, FLAT_JET, consts)
    for i, s in enumerate(spec.state):
        kind = "input residual" if f[i].free_symbols & set(u) else "state residual"
        _check(spec, f"{kind} d/dt {s} - f_{s}", [dxs[i] - fx[i]])
    h = sp.Matrix(spec.flat_output)
    _check(spec, "output residual h(x(F)) - F", h.subs(on_flat, simultaneous=True) - sp.Matrix(F[0]))
    # tracking: the extended system and the flat output's derivatives along it
    xi = sp.Matrix(spec.tracking_state)
    mu = sp.Matrix(spec.tracking_inputs)
    plant = sp.Matrix(spec.plant_input)
    fxi = sp.Matrix([*f.subs(dict(zip(u, plant, strict=True)), simultaneous=True),
                     *(rate for _, rate in spec.extension)]).applyfunc(_cancel)
    jet_along = dict(zip(xi, fxi, strict=True))
    derivs = [h.T]
    while True:
        nxt = d_dt(derivs[-1], jet_along, (*consts, *mu)).applyfunc(_cancel)
        gain = nxt.T.jacobian(mu)
        if any(_nonzero(g) for g in gain):  # a generic point first: a nonzero gain needs no simplify
            break
        derivs.append(nxt.subs({m_: 0 for m_ in mu}).applyfunc(_cancel))
        if len(derivs) > 4:
            raise SpecError(f"model {spec.name}: tracking inputs do not appear in the flat output's first "
                            "4 derivatives")
    r = len(derivs)
    gain = gain.applyfunc(_tidy)
    drift = nxt.T.subs({m_: 0 for m_ in mu}).applyfunc(_tidy)
    # affine in mu exactly when the gain d F^(r) / d mu is free of mu; then F^(r) = drift + gain mu
    if gain.free_symbols & set(mu) or not _nonzero(gain.det()):
        raise SpecError(f"model {spec.name}: F^({r}) is not affine in the tracking inputs with an invertible gain")
    jet = sp.Matrix.vstack(*derivs)
    if xi.shape[0] != 2 * r:
        raise SpecError(f"model {spec.name}: tracking state has {xi.shape[0]} entries, the flat jet "
                        f"rows 0..{r - 1} have {2 * r}")
    w = sp.Matrix(sp.symbols("w_1 w_2", real=True))
    det = _tidy(gain.det())
    pythagoras = {sp.sin(s) ** 2: 1 - sp.cos(s) ** 2 for s in spec.angles}
    exact = (gain.adjugate() * (w - drift) / det).applyfunc(
        lambda e: sp.expand(sp.expand(sp.powsimp(sp.expand(e))).subs(pythagoras)))
    dec = exact.applyfunc(lambda e: _regularise(sp.expand(e), spec.speed))
    # round trips and the tracking inputs (exact decouple) against the stated flat inputs
    xif = sp.Matrix(spec.tracking_from_flat)
    on_xi = dict(zip(xi, xif, strict=True))
    _check(spec, "round trip flat -> tracking state -> flat", (jet.subs(on_xi, simultaneous=True) - rows(r)))
    _check(spec, "tracking state residual xi(F)[:n] - x(F)", (xif[: x.shape[0], 0] - xs))
    mu_flat = exact.subs({**on_xi, w[0]: F[r][0], w[1]: F[r][1]}, simultaneous=True)
    _check(spec, "tracking input residual plant_input(xi(F), decouple(F^(r))) - u(F)",
           plant.subs({**on_xi, **dict(zip(mu, mu_flat, strict=True))}, simultaneous=True) - us)
    pos = {spec.speed: sp.Symbol(spec.speed.name, positive=True)}
    back = xif.subs({F[k][i]: jet[k, i] for k in range(r) for i in range(2)}, simultaneous=True).subs(pos)
    diffs = [sp.sin(b_ - s.subs(pos)) if s in spec.angles else b_ - s.subs(pos) for b_, s in zip(back, xi, strict=True)]
    _check(spec, f"round trip tracking state -> flat -> tracking state ({spec.branch})", diffs)
    proofs = (
        "constraint residual A(q) S(q)",
        *(f"state/input residual d/dt {s} - f_{s}" for s in spec.state),
        "output residual h(x(F)) - F",
        "round trip flat -> tracking state -> flat",
        "tracking state residual xi(F)[:n] - x(F)",
        "tracking input residual plant_input(xi(F), decouple(F^(r))) - u(F)",
        f"round trip tracking state -> flat -> tracking state ({spec.branch}; angles modulo pi)",
    )
    return Derived(spec, S, f, fxi, jet, drift, gain, dec, r, proofs)
