"""The printed reduced models (eqs 23 and 24, normalised notation) emitted as NumPy code.

The review stage integrates them open loop to measure the consequences of their sign and
factor errors; it does not import SymPy, so the transcriptions of :mod:`derive.printed`
reach it as generated code (``generated/printed_model.py``), through the same emitter as
the model itself. Wrong on purpose: never use these for control.
"""

from __future__ import annotations

import sympy as sp

from derive import printed as pr
from derive.catalog import PARAMS_ARG, STATE_ARG, TORQUE_ARG, Out, Spec
from derive.emit import HEADER, numpy_function

_PRELUDE = '''"""The dissertation's eqs 23 and 24 exactly as printed (sign and factor errors included).

For the review stage's open-loop consequences only (``review/``); the correct model is
``numpy_model.dynamics``. Same argument layout: ``state [x, y, theta, v, omega]``,
``torque [tau_r, tau_l]``, ``params [m, I, b, d, r]``, leading batch axes broadcast.
"""

import numpy as np


def _vec(items):
    """Stack scalars/arrays along a new last axis, broadcasting constants."""
    return np.stack(np.broadcast_arrays(*items), axis=-1)

'''


def printed_state_equations() -> dict[str, sp.Matrix]:
    """``{"eq 23": f, "eq 24": f}``: the state equations as printed, in the derivation's symbols."""
    p23, _ = pr.normalise(pr.eq_23())
    p24, _ = pr.normalise(pr.eq_24())
    return {"eq 23": p23["state form"], "eq 24": p24["A(x)"] * p24["x"] + p24["input matrix"] * p24["u"]}


def specs() -> list[Spec]:
    """The emitted functions ``eq23_dynamics`` and ``eq24_dynamics``."""
    f = printed_state_equations()
    return [
        Spec("eq23_dynamics", "State derivative of eq 23 as printed.", "eq 23 (as printed: wrong torque signs)",
             (STATE_ARG, TORQUE_ARG, PARAMS_ARG), (Out("state_dot", f["eq 23"], "d/dt [x, y, theta, v, omega]"),)),
        Spec("eq24_dynamics", "State derivative of eq 24 as printed.",
             "eq 24 (as printed: wrong torque signs, yaw inertia factor dropped)",
             (STATE_ARG, TORQUE_ARG, PARAMS_ARG), (Out("state_dot", f["eq 24"], "d/dt [x, y, theta, v, omega]"),)),
    ]


def printed_model_module() -> str:
    """The whole ``generated/printed_model.py``."""
    catalog = specs()
    names = ", ".join(f'"{s.name}"' for s in catalog)
    body = "\n\n".join(numpy_function(s) for s in catalog)
    return (HEADER.format(source="derive/errata/printed_models.py, derive/emit.py") + _PRELUDE
            + f"\n__all__ = [{names}]\n\n\n" + body)
