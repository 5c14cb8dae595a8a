"""The declarative model spec: what a platform's file under ``derive/models/`` states.

A spec is data: the generalised coordinates ``q``, the nonholonomic constraints
``A(q) q' = 0`` (dissertation eqs 1-2 for the differential drive), the quasi-velocities that
complete them to a basis of ``q'`` (eq 9), which quasi-velocities are integrated (their rate
is then an input, as ``v`` with ``u_bar = v'`` in eq 37), the parameters with units and
defaults, the flat output, the user-stated flat parametrisation of states and inputs
(eqs 35-39 for the differential drive), the tracking extension (the states a dynamic
feedback adds so the flat output's r-th derivative is an invertible function of the
tracking inputs, eqs 38 and 51-52) and the limits. :mod:`derive.models.pipeline` derives
everything else and proves the stated parametrisation before anything is emitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class Param:
    """A model parameter: symbol (positive), unit and default value."""

    symbol: sp.Symbol
    unit: str
    default: float
    doc: str


@dataclass(frozen=True)
class Limit:
    """A limited quantity: its value along a flat jet (``|.|`` is applied) and its default bound."""

    name: str
    unit: str
    default: float
    expr: sp.Expr
    doc: str


@dataclass(frozen=True, eq=False)
class ModelSpec:
    """One platform, stated declaratively (see the module docstring and docs/MODELS.md).

    Hashed by identity, so its derivation can be cached.

    Attributes
    ----------
    name, title, refs
        Model name (``car``), one-line title, and what it derives (dissertation equations or
        the literature) for the generated docstrings.
    coordinates
        Generalised coordinates ``q`` (configuration).
    velocities
        Symbols for ``q'``, in the order of ``coordinates``.
    constraints
        ``A(q)``, ``k x n``: the nonholonomic constraints ``A(q) q' = 0``.
    quasi
        ``(symbol, row)`` pairs: quasi-velocity ``nu_i = row . q'``; with the constraints they
        must determine ``q'`` (``[A; Phi]`` invertible), which gives ``q' = S(q) nu`` (eq 9).
    integrated
        ``(quasi-velocity, input)`` pairs: a quasi-velocity kept as a state, its rate an input.
    inputs
        Input symbols in order: each non-integrated quasi-velocity or an integrated one's rate.
    params
        Parameters (units, defaults).
    flat_output
        The flat output ``(F1, F2)`` as functions of ``q``.
    flat_order
        ``K``: the parametrisation uses the flat jet rows ``0..K``.
    flat_state, flat_input
        User-stated ``x(F, ..., F^(K))`` and ``u(F, ..., F^(K))``.
    extension
        ``(symbol, rate)`` pairs: states of the tracking extension and their time derivatives
        (in the tracking state and the tracking inputs).
    tracking_inputs
        Inputs of the extended (tracking) system, what ``decouple`` returns.
    plant_input
        ``u`` as a function of the tracking state and the tracking inputs.
    tracking_from_flat
        User-stated tracking state from the flat jet rows ``0..r-1``.
    speed
        The symbol whose inverse powers ``decouple`` regularises (``v -> v / (v^2 + eps^2)``).
    angles
        Tracking-state symbols compared modulo pi in the round trips (``sin`` of the difference).
    limits
        Limited quantities along a flat jet.
    units
        Unit of every state, input, tracking-state and tracking-input symbol, by name.
    kinetic_energy
        ``T(q, q')`` where the spec has a torque-level (Lagrangian) model, else ``None``
        (kinematic model only); :mod:`derive.models.lagrange` derives eqs 12-24 from it.
    actuator_power
        Virtual power ``P(q, q', tau)`` of the actuators, linear in ``torques``: its gradient
        in ``q'`` is the generalised force ``E(q) tau`` of eq 12 (virtual work).
    torques
        The torque-level model's inputs (one per quasi-velocity: the reduced model is inverted).
    dynamic_params
        Parameters of the torque-level model only (mass properties, wheel radius); its maps
        take the kinematic parameters, then these.
    branch
        Assumptions under which the round trips hold (positive symbols substituted), as text.
    state_order
        The state's order if not coordinates-then-integrated (a permutation of those).
    """

    name: str
    title: str
    refs: str
    coordinates: tuple[sp.Symbol, ...]
    velocities: tuple[sp.Symbol, ...]
    constraints: sp.Matrix
    quasi: tuple[tuple[sp.Symbol, tuple[sp.Expr, ...]], ...]
    integrated: tuple[tuple[sp.Symbol, sp.Symbol], ...]
    inputs: tuple[sp.Symbol, ...]
    params: tuple[Param, ...]
    flat_output: tuple[sp.Expr, sp.Expr]
    flat_order: int
    flat_state: tuple[sp.Expr, ...]
    flat_input: tuple[sp.Expr, ...]
    extension: tuple[tuple[sp.Symbol, sp.Expr], ...]
    tracking_inputs: tuple[sp.Symbol, ...]
    plant_input: tuple[sp.Expr, ...]
    tracking_from_flat: tuple[sp.Expr, ...]
    speed: sp.Symbol
    angles: tuple[sp.Symbol, ...]
    limits: tuple[Limit, ...]
    units: dict[str, str]
    kinetic_energy: sp.Expr | None = None
    actuator_power: sp.Expr | None = None
    torques: tuple[sp.Symbol, ...] = ()
    dynamic_params: tuple[Param, ...] = ()
    branch: str = "forward branch: speed > 0"
    state_order: tuple[sp.Symbol, ...] = ()

    @property
    def state(self) -> tuple[sp.Symbol, ...]:
        """The state: ``state_order``, else the coordinates then the integrated quasi-velocities."""
        return self.state_order or (*self.coordinates, *(nu for nu, _ in self.integrated))

    @property
    def tracking_state(self) -> tuple[sp.Symbol, ...]:
        """The tracking state: the state, then the extension states."""
        return (*self.state, *(s for s, _ in self.extension))

    @property
    def param_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(p.symbol for p in self.params)

    @property
    def has_torque_model(self) -> bool:
        """Whether the spec states a torque-level (Lagrangian) model."""
        return self.kinetic_energy is not None


def jet_symbols(order: int) -> list[tuple[sp.Symbol, sp.Symbol]]:
    """Flat-jet symbols ``[(F1, F2), (F1_d1, F2_d1), ...]`` up to ``order`` (the names of derive.symbols.F)."""
    from derive.symbols import F

    return F[: order + 1]


def heading_speed(rows, k: int = 1) -> tuple[sp.Expr, sp.Expr]:
    """``atan2(F2', F1')`` and ``|F'|``: the heading and speed of the point ``F`` (eq 39)."""
    p, q = rows[k]
    return sp.atan2(q, p), sp.sqrt(p**2 + q**2)


def curvature(rows) -> sp.Expr:
    """Signed curvature ``(F1' F2'' - F2' F1'') / |F'|^3`` of the path of ``F``."""
    (p, q), (pp, qq) = rows[1], rows[2]
    return (p * qq - q * pp) / (p**2 + q**2) ** sp.Rational(3, 2)


def tangential_acceleration(rows) -> sp.Expr:
    """``(F1' F1'' + F2' F2'') / |F'|``: the rate of the speed ``|F'|``."""
    (p, q), (pp, qq) = rows[1], rows[2]
    return (p * pp + q * qq) / sp.sqrt(p**2 + q**2)
