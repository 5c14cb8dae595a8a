"""Robot models by name: ``names()`` and ``get(name)`` over the generated maps of every platform.

Each platform is a spec under ``derive/models/`` (docs/MODELS.md); ``make derive`` proves its
flat parametrisation and emits ``flatsim._generated.<name>_numpy`` and ``<name>_casadi``,
whose ``MODEL`` table gives every name, unit, default and limit used here (nothing is
typed twice). :class:`Model` wraps those maps with batch broadcasting and parameter
handling. ``flatsim.model`` stays the differential drive's torque-level API; the
``diffdrive`` model here is its extended kinematic model (dissertation eq 37), on which the
dissertation's flatness controller is designed.

Tracking (the decoupling of eqs 38 and 51-52, generalised): ``state_to_jet`` and
``decouple`` act on the *tracking state* (``tracking_state_names``: the state, then the
states of a dynamic extension, e.g. the car's acceleration ``a``) and ``decouple`` returns
the *tracking inputs* (``tracking_input_names``); ``plant_input`` turns them into model
inputs and ``tracking_dynamics`` integrates the tracking state. For ``diffdrive`` the
tracking state and inputs are the state and inputs.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Model", "get", "names"]

def _discover() -> tuple[str, ...]:
    """The platforms with generated maps: every ``flatsim._generated.<name>_numpy`` (sorted).

    The list is written once, in ``derive/models/__init__.py``; ``make derive`` emits one
    module per platform, and this reads what was emitted.
    """
    package = importlib.import_module("flatsim._generated")
    return tuple(sorted(info.name.removesuffix("_numpy") for info in pkgutil.iter_modules(package.__path__)
                        if info.name.endswith("_numpy")))


_NAMES = _discover()

Params = Mapping[str, float] | ArrayLike | None


@dataclass(frozen=True)
class Model:
    """One platform's maps; every method broadcasts over leading batch axes.

    Attributes
    ----------
    name : str
        Model name (``"car"``).
    state_names, input_names, param_names : tuple of str
        Order of the last axis of states, inputs and parameter arrays.
    param_units : dict of str to str
        Unit of each parameter (``{"L": "m"}``).
    default_params : dict of str to float
        Default value of each parameter.
    flat_names : tuple of (str, str)
        The flat output, in the state's names (the car's rear-axle midpoint ``("x", "y")``).
    flat_order : int
        ``K``: ``flat_to_state`` and ``flat_to_input`` take jets of shape ``(..., K + 1, 2)``.
    limits : dict of str to float
        Default bound of each limited quantity: ``delta_max`` (rad, steering angle),
        ``curvature_max`` (1/m, path curvature of the rear axle), ``jackknife_max`` (rad,
        hitch angle); units also in ``limit_units``.
    relative_degree : int
        ``r``: the flat output's r-th derivative is ``w`` under ``decouple``.
    tracking_state_names, tracking_input_names : tuple of str
        The tracking state (state, then extension states) and the tracking inputs.
    """

    name: str
    title: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    param_names: tuple[str, ...]
    param_units: dict[str, str]
    default_params: dict[str, float]
    flat_names: tuple[str, str]
    flat_order: int
    limits: dict[str, float]
    limit_units: dict[str, str]
    relative_degree: int
    tracking_state_names: tuple[str, ...]
    tracking_input_names: tuple[str, ...]
    units: dict[str, str]
    _numpy: ModuleType = field(repr=False, compare=False)
    torque_state_names: tuple[str, ...] = ()
    torque_names: tuple[str, ...] = ()
    torque_rate_names: tuple[str, ...] = ()
    torque_param_names: tuple[str, ...] = ()
    torque_param_units: dict[str, str] = field(default_factory=dict)
    torque_default_params: dict[str, float] = field(default_factory=dict)
    torque_flat_order: int = 0

    @property
    def has_torque_model(self) -> bool:
        """Whether the platform has a torque-level (Lagrangian) model (``torque_*`` maps)."""
        return bool(self.torque_names)

    # -- parameters ---------------------------------------------------------------------
    def params_array(self, params: Params = None) -> NDArray[np.float64]:
        """``params`` as an array in ``param_names`` order (None: the defaults; a dict may omit keys).

        Raises ``ValueError`` naming the field for an unknown key or a wrong length.
        """
        return _params(params, self.param_names, self.default_params, f"model {self.name}")

    def torque_params_array(self, params: Params = None) -> NDArray[np.float64]:
        """``params`` of the torque-level maps, in ``torque_param_names`` order (kinematic, then mass
        properties); None: the defaults; a dict may omit keys. Errors name the field."""
        self._require_torque()
        return _params(params, self.torque_param_names, self.torque_default_params,
                       f"the torque model of {self.name}")

    def _require_torque(self) -> None:
        if not self.has_torque_model:
            raise ValueError(f"model: {self.name} has no torque-level model (its spec states no kinetic energy); "
                             f"models with one: {', '.join(n for n in names() if get(n).has_torque_model)}")

    def _call(self, map_name: str, *args: Any) -> Any:
        return getattr(self._numpy, f"{self.name}_{map_name}")(*args)

    def _jet(self, jet: ArrayLike, rows: int, what: str) -> NDArray[np.float64]:
        arr = np.asarray(jet, dtype=float)
        if arr.ndim < 2 or arr.shape[-1] != 2 or arr.shape[-2] < rows:
            raise ValueError(f"{what}: model {self.name} needs a flat jet of shape (..., {rows}, 2), "
                             f"got {arr.shape}")
        return arr[..., :rows, :]

    # -- the model ----------------------------------------------------------------------
    def dynamics(self, state: ArrayLike, inputs: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """State derivative ``x' = f(x, u)``, shape ``(..., n)`` (eqs 9 and 37 for this platform)."""
        return np.asarray(self._call("dynamics", state, inputs, self.params_array(params)))

    def flat_to_state(self, jet: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """State from the flat jet ``(..., K + 1, 2)`` (eq 39 for this platform; forward branch)."""
        return np.asarray(self._call("flat_to_state", self._jet(jet, self.flat_order + 1, "jet"),
                                     self.params_array(params)))

    def flat_to_input(self, jet: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Inputs from the flat jet ``(..., K + 1, 2)`` (eq 39 for this platform; forward branch)."""
        return np.asarray(self._call("flat_to_input", self._jet(jet, self.flat_order + 1, "jet"),
                                     self.params_array(params)))

    def state_to_flat(self, state: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Flat output ``(..., 2)`` of a state (eq 35 for this platform)."""
        return np.asarray(self._call("state_to_flat", state, self.params_array(params)))

    def limit_values(self, jet: ArrayLike, params: Params = None) -> dict[str, NDArray[np.float64]]:
        """``{limit name: |limited quantity|}`` along a flat jet ``(..., K + 1, 2)``, for ``limits``."""
        if not self.limits:
            return {}
        values = np.asarray(self._call("limit_values", self._jet(jet, self.flat_order + 1, "jet"),
                                       self.params_array(params)))
        return {name: values[..., i] for i, name in enumerate(self.limits)}  # limits keep the emitted order

    # -- tracking -----------------------------------------------------------------------
    def state_to_jet(self, state: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Flat output derivatives ``0..r-1`` ``(..., r, 2)`` from the tracking state (eq 40)."""
        return np.asarray(self._call("state_to_jet", state, self.params_array(params)))

    def decouple(self, state: ArrayLike, w: ArrayLike, params: Params = None, *,
                 epsilon: float = 0.0) -> NDArray[np.float64]:
        """Tracking inputs for which the flat output's r-th derivative is ``w`` (eq 38 inverted).

        ``state`` is the tracking state; exact for ``epsilon = 0`` (singular at zero speed),
        ``1/speed`` replaced by ``speed / (speed^2 + epsilon^2)`` otherwise, as eqs 51-52's
        controller does for the differential drive.
        """
        return np.asarray(self._call("decouple", state, w, np.array([epsilon], dtype=float),
                                     self.params_array(params)))

    def tracking_dynamics(self, state: ArrayLike, inputs: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Derivative of the tracking state under the tracking inputs."""
        return np.asarray(self._call("tracking_dynamics", state, inputs, self.params_array(params)))

    def plant_input(self, state: ArrayLike, inputs: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Model inputs from the tracking state and tracking inputs (the extension's output)."""
        return np.asarray(self._call("plant_input", state, inputs, self.params_array(params)))

    def flat_to_tracking_state(self, jet: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Tracking state from the flat jet rows ``0..r-1`` (inverse of :meth:`state_to_jet`)."""
        return np.asarray(self._call("flat_to_tracking_state", self._jet(jet, self.relative_degree, "jet"),
                                     self.params_array(params)))

    # -- the torque-level model (derive/models/lagrange.py) ---------------------------------
    def torque_dynamics(self, state: ArrayLike, torque: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Torque-level model ``x' = f(x, tau)`` on ``torque_state_names`` (eqs 20-24 for this platform)."""
        return np.asarray(self._call("torque_dynamics", state, torque, self.torque_params_array(params)))

    def inverse_dynamics(self, state: ArrayLike, rates: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Torques ``(..., len(torque_names))`` that give the quasi-velocity rates ``torque_rate_names`` (eq 19)."""
        return np.asarray(self._call("inverse_dynamics", state, rates, self.torque_params_array(params)))

    def constraint_forces(self, state: ArrayLike, rates: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Constraint forces ``lambda`` (N, one per no-slip constraint) along a motion (eq 12)."""
        return np.asarray(self._call("constraint_forces", state, rates, self.torque_params_array(params)))

    def kinetic_energy(self, state: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Kinetic energy ``T`` (J) of a torque-model state, shape ``(...,)``."""
        return np.asarray(self._call("kinetic_energy", state, self.torque_params_array(params)))[..., 0]

    def flat_to_torque_state(self, jet: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Torque-model state from the flat jet ``(..., torque_flat_order + 1, 2)`` (forward branch)."""
        self._require_torque()
        return np.asarray(self._call("flat_to_torque_state", self._jet(jet, self.torque_flat_order + 1, "jet"),
                                     self.torque_params_array(params)))

    def flat_to_torque(self, jet: ArrayLike, params: Params = None) -> NDArray[np.float64]:
        """Torques from the flat jet ``(..., torque_flat_order + 1, 2)`` (eq 19 on the flat motion)."""
        self._require_torque()
        return np.asarray(self._call("flat_to_torque", self._jet(jet, self.torque_flat_order + 1, "jet"),
                                     self.torque_params_array(params)))

    def casadi_functions(self) -> dict[str, Any]:
        """``{"<name>_<map>": casadi.Function}``: the same maps, arguments in the NumPy order
        (``decouple`` takes ``epsilon`` as a 1-vector before ``params``)."""
        module = importlib.import_module(f"flatsim._generated.{self.name}_casadi")
        functions: dict[str, Any] = module.functions()
        return functions


def _params(params: Params, names_: tuple[str, ...], defaults: Mapping[str, float], what: str
            ) -> NDArray[np.float64]:
    """``params`` (None, a dict over ``names_`` that may omit keys, or an array) as an array in ``names_`` order."""
    if params is None:
        params = {}
    if isinstance(params, Mapping):
        unknown = sorted(set(params) - set(names_))
        if unknown:
            raise ValueError(f"params: unknown {unknown[0]!r} for {what}; known: {', '.join(names_) or '(none)'}")
        values = {**defaults, **params}
        return np.array([float(values[k]) for k in names_], dtype=float)
    arr = np.asarray(params, dtype=float)
    if arr.shape[-1:] != (len(names_),):
        raise ValueError(f"params: {what} takes {len(names_)} values ({', '.join(names_) or 'none'}), "
                         f"got shape {arr.shape}")
    return arr


def _torque_fields(meta: Mapping[str, Any] | None) -> dict[str, Any]:
    if not meta:
        return {}
    return {"torque_state_names": tuple(meta["state_names"]), "torque_names": tuple(meta["torque_names"]),
            "torque_rate_names": tuple(meta["rate_names"]), "torque_param_names": tuple(meta["param_names"]),
            "torque_param_units": dict(meta["param_units"]),
            "torque_default_params": {k: float(v) for k, v in meta["default_params"].items()},
            "torque_flat_order": int(meta["flat_order"])}


def names() -> list[str]:
    """The model names, sorted: ``["car", "diffdrive", "trailer"]``."""
    return list(_NAMES)


def get(name: str) -> Model:
    """The :class:`Model` called ``name``; an unknown name raises a one-line ``ValueError``."""
    if name not in _NAMES:
        raise ValueError(f"model: unknown {name!r}; known: {', '.join(_NAMES)}")
    return _load(name)


_CACHE: dict[str, Model] = {}


def _load(name: str) -> Model:
    if name not in _CACHE:
        module = importlib.import_module(f"flatsim._generated.{name}_numpy")
        meta = module.MODEL
        _CACHE[name] = Model(
            name=meta["name"],
            title=meta["title"],
            state_names=tuple(meta["state_names"]),
            input_names=tuple(meta["input_names"]),
            param_names=tuple(meta["param_names"]),
            param_units=dict(meta["param_units"]),
            default_params={k: float(v) for k, v in meta["default_params"].items()},
            flat_names=(meta["flat_names"][0], meta["flat_names"][1]),
            flat_order=int(meta["flat_order"]),
            limits={k: float(meta["limits"][k]) for k in meta["limit_names"]},
            limit_units=dict(meta["limit_units"]),
            relative_degree=int(meta["relative_degree"]),
            tracking_state_names=tuple(meta["tracking_state_names"]),
            tracking_input_names=tuple(meta["tracking_input_names"]),
            units=dict(meta["units"]),
            _numpy=module,
            **_torque_fields(meta.get("torque")),
        )
    return _CACHE[name]
