"""The Lagrangian (torque-level) model of any spec: eqs 12-24 of the dissertation, generalised.

For a :class:`~derive.models.spec.ModelSpec` that states a kinetic energy ``T(q, q')``, the
virtual power of its actuators ``P(q, q', tau)`` and the torques ``tau``, this module derives

- the Euler-Lagrange terms of eq 12: ``M(q)`` (the Hessian of ``T`` in ``q'``, eq 13), the
  velocity terms ``h = V(q, q') q'`` (eq 13, by Euler's theorem) and ``E(q)`` (the gradient
  of ``P`` in ``q'``, virtual work);
- the projection on the constraint's null space (eqs 14-19): ``M_bar = S^T M S``,
  ``V_bar = S^T (M S' + V S) nu`` and ``E_bar = S^T E``, with ``S`` of eq 9 from
  :func:`derive.models.pipeline.null_space`;
- the reduced model ``x' = f(x, tau)`` on the torque state (the kinematic state, then the
  quasi-velocities that the kinematic model takes as inputs; eqs 20-24), its inverse
  ``tau = E_bar^-1 (M_bar nu' + V_bar)`` (eq 19 solved for ``tau``) and the constraint
  multipliers ``lambda`` of eq 12 on the admissible motion;
- the flatness of the torque model: the torque state and the torques as functions of the
  flat jet (eq 39 carried one derivative further, as :mod:`derive.flatness` does for the
  differential drive);

and proves, before anything is emitted, that the reduced model conserves energy
(``d/dt T = tau . E_bar^T nu``: the constraint forces do no work, eq 10), that the inverse
dynamics inverts it, and that the flat torques reproduce the flat motion (eq 34).
:mod:`derive.lagrangian` and :mod:`derive.projection` are this module applied to the
differential drive's spec (the dissertation's eqs 12-24).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive.models import pipeline
from derive.models.pipeline import FLAT_JET, SpecError, _tidy, _zero, rows
from derive.models.spec import ModelSpec
from derive.symbols import d_dt

_TRIG = (sp.sin, sp.cos, sp.tan)


def _trig_canonical(expr: sp.Expr) -> sp.Expr | None:
    """A rational function of ``sin``/``cos``/``tan`` of symbol angles in a canonical form.

    Sums of angles expanded; ``sin a -> s``, ``cos a -> c``, ``tan a -> s / c``; the fraction
    cancelled, numerator and denominator reduced modulo ``s^2 + c^2 - 1`` (degree at most one
    in ``s``), cancelled again. ``None`` when an angle is not a symbol.
    """
    expr = sp.expand_trig(expr)
    angles = sorted({a.args[0] for a in expr.atoms(*_TRIG)}, key=sp.default_sort_key)
    if any(not ang.is_Symbol for ang in angles):
        return None
    sub, back, pairs = {}, {}, []
    for k, ang in enumerate(angles):
        s_, c_ = sp.Dummy(f"s{k}"), sp.Dummy(f"c{k}")
        sub.update({sp.tan(ang): s_ / c_, sp.sin(ang): s_, sp.cos(ang): c_})
        back.update({s_: sp.sin(ang), c_: sp.cos(ang)})
        pairs.append((s_, c_))
    num, den = sp.fraction(sp.cancel(expr.subs(sub)))
    for s_, c_ in pairs:
        num = sp.rem(sp.expand(num), s_**2 + c_**2 - 1, s_) if num.has(s_) else num
        den = sp.rem(sp.expand(den), s_**2 + c_**2 - 1, s_) if den.has(s_) else den
    return sp.factor_terms(sp.cancel(num / den)).subs(back)


def _simp(expr: sp.Expr) -> sp.Expr:
    """The form every derived term is kept in: :func:`sympy.simplify` for a rational
    expression; for one with trigonometric functions :func:`_trig_canonical` (``simplify``'s
    search is exponential on those: the car's reduced model took minutes), then ``simplify``
    if no trigonometric function is left. For the differential drive this gives eq 13's forms."""
    if expr.has(*_TRIG):
        canonical = _trig_canonical(expr)
        expr = _tidy(expr) if canonical is None else canonical
        if expr.has(*_TRIG):
            return expr
    return sp.simplify(expr)


def _inverse(matrix: sp.Matrix) -> sp.Matrix:
    """``matrix^-1`` as adjugate over determinant, each in :func:`_simp` form (no elimination)."""
    det = _simp(matrix.det())
    return (matrix.adjugate().applyfunc(_simp) / det)


def _rate(s: sp.Symbol) -> sp.Symbol:
    """The symbol of ``s``'s time derivative: ``v -> v_dot``, ``delta_dot -> delta_ddot``."""
    name = s.name[: -len("_dot")] + "_ddot" if s.name.endswith("_dot") else s.name + "_dot"
    return sp.Symbol(name, real=True)


@cache
def null_space(spec: ModelSpec) -> sp.Matrix:
    """``S(q)`` of eq 9, as :func:`derive.models.pipeline.derive` derived it (once per spec)."""
    return pipeline.derive(spec).null_space


def constants(spec: ModelSpec) -> tuple[sp.Symbol, ...]:
    """Every parameter of the spec, kinematic then dynamic: time-invariant for :func:`d_dt`."""
    return (*spec.param_symbols, *(p.symbol for p in spec.dynamic_params))


def q_jet(spec: ModelSpec) -> dict[sp.Symbol, sp.Symbol]:
    """``{q_i: q_i', q_i': q_i''}``: time derivatives of the configuration jet."""
    q, qd = spec.coordinates, spec.velocities
    return {**dict(zip(q, qd, strict=True)), **{s: _rate(s) for s in qd}}


def quasi(spec: ModelSpec) -> sp.Matrix:
    """The quasi-velocities ``nu`` (eq 9's ``v_bar``)."""
    return sp.Matrix([s for s, _ in spec.quasi])


def quasi_rates(spec: ModelSpec) -> sp.Matrix:
    """Symbols of ``nu'`` (``v_dot``, ``omega_dot`` for the differential drive)."""
    return sp.Matrix([_rate(s) for s, _ in spec.quasi])


def _require(spec: ModelSpec) -> None:
    """The dynamic part of a spec must be complete and well formed (else :class:`SpecError`)."""
    if spec.kinetic_energy is None or spec.actuator_power is None or not spec.torques:
        raise SpecError(f"model {spec.name}: a torque-level model needs kinetic_energy, actuator_power and torques")
    qd, tau = sp.Matrix(spec.velocities), sp.Matrix(spec.torques)
    if sp.hessian(spec.kinetic_energy, qd).free_symbols & set(qd):
        raise SpecError(f"model {spec.name}: kinetic_energy is not a quadratic form in the velocities")
    power = sp.expand(spec.actuator_power)
    if sp.hessian(power, tau) != sp.zeros(len(tau)) or sp.expand(power.subs(dict.fromkeys(tau, 0))) != 0:
        raise SpecError(f"model {spec.name}: actuator_power must be linear in the torques")
    if len(spec.torques) != len(spec.quasi):
        raise SpecError(f"model {spec.name}: {len(spec.torques)} torques for {len(spec.quasi)} quasi-velocities "
                        "(the reduced model must be fully actuated to be inverted)")


# -- eq 12-13: the Lagrangian terms ------------------------------------------------------------
@cache
def mass_matrix(spec: ModelSpec) -> sp.Matrix:
    """Inertia matrix ``M(q)`` of eq 13: the Hessian of ``T`` in the velocities."""
    _require(spec)
    return sp.hessian(spec.kinetic_energy, sp.Matrix(spec.velocities)).applyfunc(_simp)


@cache
def euler_lagrange_lhs(spec: ModelSpec) -> sp.Matrix:
    """Left side ``d/dt dT/dq' - dT/dq`` of the Euler-Lagrange equations (eq 12)."""
    T = spec.kinetic_energy
    dT_dqd = sp.Matrix([sp.diff(T, s) for s in spec.velocities])
    dT_dq = sp.Matrix([sp.diff(T, s) for s in spec.coordinates])
    return (d_dt(dT_dqd, q_jet(spec), constants(spec)) - dT_dq).applyfunc(sp.expand)


@cache
def coriolis_vector(spec: ModelSpec) -> sp.Matrix:
    """Velocity-product terms ``h(q, q') = lhs - M q''`` of eq 12."""
    q_ddot = sp.Matrix([_rate(s) for s in spec.velocities])
    return (euler_lagrange_lhs(spec) - mass_matrix(spec) * q_ddot).applyfunc(_simp)


@cache
def coriolis_matrix(spec: ModelSpec) -> sp.Matrix:
    """Centripetal/Coriolis matrix ``V(q, q')`` with ``V q' = h`` (eq 13).

    ``h`` is homogeneous of degree two in ``q'``, so by Euler's theorem
    ``h = (1/2) (dh/dq') q'``; that factorisation is the one eq 13 prints.
    """
    return (coriolis_vector(spec).jacobian(sp.Matrix(spec.velocities)) / 2).applyfunc(_simp)


@cache
def generalized_forces(spec: ModelSpec) -> sp.Matrix:
    """Generalised forces of the actuators: the gradient of their power in ``q'`` (right side of eq 12)."""
    _require(spec)
    return sp.Matrix([sp.diff(spec.actuator_power, s) for s in spec.velocities]).applyfunc(_simp)


@cache
def input_matrix(spec: ModelSpec) -> sp.Matrix:
    """Actuation matrix ``E(q)`` with ``generalized_forces = E tau`` (eq 13)."""
    return generalized_forces(spec).jacobian(sp.Matrix(spec.torques)).applyfunc(_simp)


# -- eqs 14-24: the projection and the reduced model ---------------------------------------------
def on_manifold(spec: ModelSpec, expr):
    """Substitute the admissible velocities ``q' = S nu`` (eq 16) into ``expr``."""
    q_dot = null_space(spec) * quasi(spec)
    return expr.subs(dict(zip(spec.velocities, q_dot, strict=True)))


@cache
def reduced_mass_matrix(spec: ModelSpec) -> sp.Matrix:
    """``M_bar = S^T M S`` (eqs 14-15, 19)."""
    S = null_space(spec)
    return (S.T * mass_matrix(spec) * S).applyfunc(_simp)


@cache
def reduced_velocity_terms(spec: ModelSpec) -> sp.Matrix:
    """``V_bar = S^T (M S' + V S) nu`` (eq 18 with the product corrected, left column of eq 19).

    Eq 18 prints ``S^T (M S' + V S nu)``; the product with ``nu`` applies to both terms
    (it comes from ``M S' nu + V S nu``).
    """
    S = null_space(spec)
    S_dot = on_manifold(spec, d_dt(S, dict(zip(spec.coordinates, spec.velocities, strict=True)), constants(spec)))
    V = on_manifold(spec, coriolis_matrix(spec))
    return (S.T * (mass_matrix(spec) * S_dot + V * S) * quasi(spec)).applyfunc(_simp)


@cache
def reduced_input_matrix(spec: ModelSpec) -> sp.Matrix:
    """``E_bar = S^T E`` (eqs 14-15, right side of eq 19)."""
    return (null_space(spec).T * input_matrix(spec)).applyfunc(_simp)


@cache
def quasi_velocity_rates(spec: ModelSpec) -> sp.Matrix:
    """``nu' = M_bar^-1 (E_bar tau - V_bar)`` (eq 20, the last rows of eq 23)."""
    rhs = reduced_input_matrix(spec) * sp.Matrix(spec.torques) - reduced_velocity_terms(spec)
    return (_inverse(reduced_mass_matrix(spec)) * rhs).applyfunc(_simp)


@cache
def torque_from_rates(spec: ModelSpec) -> sp.Matrix:
    """Inverse dynamics ``tau = E_bar^-1 (M_bar nu' + V_bar)`` (eq 19 solved for ``tau``)."""
    Eb = reduced_input_matrix(spec)
    if _simp(Eb.det()) == 0:
        raise SpecError(f"model {spec.name}: E_bar = S^T E is singular: the torques do not drive every quasi-velocity")
    rhs = reduced_mass_matrix(spec) * quasi_rates(spec) + reduced_velocity_terms(spec)
    return (_inverse(Eb) * rhs).applyfunc(_simp)


@cache
def constraint_multipliers(spec: ModelSpec) -> sp.Matrix:
    """Constraint forces ``lambda`` of eq 12 along an admissible motion: state and ``nu'`` given.

    Eq 12, ``M q'' + V q' = E tau - A^T lambda``, on the admissible motion ``q' = S nu``,
    ``q'' = S nu' + S' nu`` with the torques of the inverse dynamics (eq 19): ``A^T lambda``
    is what remains, and ``A`` has full row rank, so
    ``lambda = (A A^T)^-1 A (E tau - V q' - M q'')``. Given the motion rather than the torques
    (``lambda(x, tau)`` is this with ``nu'`` of eq 20, :func:`derive.projection.constraint_multiplier`),
    so that its size stays that of the inverse dynamics. These are the lateral forces the wheels
    must carry to prevent side slip (compare with a friction limit).
    """
    A = on_manifold(spec, spec.constraints)
    S, nu = null_space(spec), quasi(spec)
    S_dot = on_manifold(spec, d_dt(S, dict(zip(spec.coordinates, spec.velocities, strict=True)), constants(spec)))
    q_dot = S * nu
    q_ddot = S * quasi_rates(spec) + S_dot * nu
    force = (input_matrix(spec) * torque_from_rates(spec) - on_manifold(spec, coriolis_matrix(spec)) * q_dot
             - mass_matrix(spec) * q_ddot)
    gram = (A * A.T).applyfunc(_simp)
    return (_inverse(gram) * (A * force).applyfunc(_simp)).applyfunc(_simp)


def torque_state(spec: ModelSpec) -> tuple[sp.Symbol, ...]:
    """The torque model's state: the kinematic state, then the quasi-velocities it takes as inputs."""
    kept = set(spec.state)
    return (*spec.state, *(s for s, _ in spec.quasi if s not in kept))


@cache
def reduced_dynamics(spec: ModelSpec) -> sp.Matrix:
    """``x' = f(x, tau)`` on :func:`torque_state`: ``q' = S nu`` (eq 9) and ``nu'`` of eq 20 (eqs 20-24)."""
    q_dot = null_space(spec) * quasi(spec)
    rates = {**dict(zip(spec.coordinates, q_dot, strict=True)),
             **dict(zip(quasi(spec), quasi_velocity_rates(spec), strict=True))}
    return sp.Matrix([rates[s] for s in torque_state(spec)])


@cache
def kinetic_energy_on_manifold(spec: ModelSpec) -> sp.Expr:
    """``T`` on the admissible motion, ``(1/2) nu^T M_bar nu``, in the torque state."""
    nu = quasi(spec)
    return sp.expand((nu.T * reduced_mass_matrix(spec) * nu)[0] / 2)


# -- flatness of the torque model --------------------------------------------------------------
def _quasi_on_flat(spec: ModelSpec) -> tuple[sp.Matrix, sp.Matrix]:
    """``nu(F)`` and ``nu'(F)``: each quasi-velocity from the kinematic parametrisation.

    An integrated quasi-velocity is a state (``flat_state``) and its rate an input
    (``flat_input``); any other is an input of the kinematic model, differentiated once more
    along the flat jet.
    """
    state, inputs = list(spec.state), list(spec.inputs)
    rate_of = dict(spec.integrated)
    nu, nu_dot = [], []
    for s, _ in spec.quasi:
        if s in rate_of:
            nu.append(spec.flat_state[state.index(s)])
            nu_dot.append(spec.flat_input[inputs.index(rate_of[s])])
        else:
            value = spec.flat_input[inputs.index(s)]
            nu.append(value)
            nu_dot.append(d_dt(value, FLAT_JET, constants(spec)))
    return sp.Matrix(nu), sp.Matrix(nu_dot)


@dataclass(frozen=True)
class TorqueModel:
    """The torque-level model of one spec and its flat parametrisation (SymPy matrices)."""

    spec: ModelSpec
    state: tuple[sp.Symbol, ...]
    mass: sp.Matrix  # M_bar
    velocity_terms: sp.Matrix  # V_bar
    input_matrix: sp.Matrix  # E_bar
    dynamics: sp.Matrix  # f(x, tau)
    inverse: sp.Matrix  # tau(x, nu')
    multipliers: sp.Matrix  # lambda(x, nu')
    energy: sp.Expr  # T(x)
    flat_state: sp.Matrix  # x(F..F^(K))
    flat_torque: sp.Matrix  # tau(F..F^(K+1))
    flat_order: int  # K + 1
    proofs: tuple[str, ...]


def _vanishes(expr: sp.Expr) -> bool:
    """Whether ``expr`` is identically zero: :func:`_trig_canonical` first, then the pipeline's passes."""
    canonical = _trig_canonical(expr)
    return canonical == 0 or _zero(expr)


def _prove(spec: ModelSpec, what: str, exprs) -> None:
    for i, e in enumerate(exprs):
        if not _vanishes(e):
            raise SpecError(f"model {spec.name}: {what} [{i}] is not identically zero: {_simp(e)}")


@cache
def torque_model(spec: ModelSpec) -> TorqueModel:
    """Derive and prove the torque-level model of ``spec`` (raises :class:`SpecError`).

    Proved symbolically, in the state and input symbols: the energy balance (the constraint
    forces do no work, eq 10) and that the inverse dynamics inverts the reduced model. The
    flat parametrisation of the torque model then holds by substitution: its coordinate rows
    and the integrated quasi-velocities' rows are the kinematic residuals that
    :func:`derive.models.pipeline.derive` proves, its other quasi-velocity rows hold by the
    definition ``nu'(F) = d/dt nu(F)``, and ``f(x, tau(x, nu'))_nu = nu'`` is an identity in
    free symbols, so it survives substituting ``x(F)`` and ``nu'(F)``.
    """
    _require(spec)
    x = torque_state(spec)
    f = reduced_dynamics(spec)
    tau = sp.Matrix(spec.torques)
    nu = quasi(spec)
    consts = constants(spec)
    T = kinetic_energy_on_manifold(spec)
    power = (tau.T * reduced_input_matrix(spec).T * nu)[0]
    _prove(spec, "energy balance d/dt T - tau . E_bar^T nu",
           [d_dt(T, dict(zip(x, f, strict=True)), (*consts, *tau)) - power])
    inverse = torque_from_rates(spec)
    on_inverse = f.subs(dict(zip(tau, inverse, strict=True)), simultaneous=True)
    _prove(spec, "inverse dynamics f(x, tau(x, nu'))_nu - nu'",
           [on_inverse[x.index(s)] - r_ for s, r_ in zip(nu, quasi_rates(spec), strict=True)])
    nu_f, nu_dot_f = _quasi_on_flat(spec)
    on_q = dict(zip(spec.state, spec.flat_state, strict=True))
    x_f = sp.Matrix([on_q[s] if s in on_q else nu_f[list(nu).index(s)] for s in x])
    subs = {**{s: on_q[s] for s in spec.coordinates}, **dict(zip(nu, nu_f, strict=True)),
            **dict(zip(quasi_rates(spec), nu_dot_f, strict=True))}
    tau_f = inverse.subs(subs, simultaneous=True)
    proofs = (
        "energy balance d/dt T - tau . E_bar^T nu (constraint forces do no work, eq 10)",
        "inverse dynamics f(x, tau(x, nu'))_nu - nu' (eq 19)",
        "torque model on the flat jet d/dt x(F) - f(x(F), tau(F)) (eq 34): the kinematic residuals above "
        "and the inverse-dynamics identity under substitution",
    )
    return TorqueModel(spec, x, reduced_mass_matrix(spec), reduced_velocity_terms(spec), reduced_input_matrix(spec),
                       f, inverse, constraint_multipliers(spec), T, x_f, tau_f, spec.flat_order + 1, proofs)


def flat_rows(spec: ModelSpec) -> sp.Matrix:
    """The jet rows ``0..K+1`` the torque maps take."""
    return rows(spec.flat_order + 2)
