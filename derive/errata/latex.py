"""LaTeX and plain-text forms of SymPy objects in the dissertation's notation."""

from __future__ import annotations

from typing import Any

import sympy as sp

from derive import printed as pr

_NAMES = pr.latex_names()
LABELS = {
    "lhs": "", "A": "A", "q_dot": r"\dot q", "S": "S", "A S": "A S", "wheel_rates": r"[\dot\theta_r, \dot\theta_l]^T",
    "M": "M", "V": "V", "E": "E", "A^T": "A^T", "M_bar": r"\bar M", "V_bar": r"\bar V", "E_bar": r"\bar E",
    "theta form": r"\dot{[x, y, \theta, v, \omega]}^T", "state form": r"\dot{[x_1, .., x_5]}^T",
    "A(x)": "A(x)", "input matrix": "B", "x": "x", "u": "u", "l_phi": r"[l^{ref}, \phi^{ref}]^T",
    "q_ref": "q_{ref}", "q_ref_dot": r"\dot q_{ref}", "q_ref_ddot": r"\ddot q_{ref}", "F_dot": r"\dot F",
    "rates": r"[\dot x, \dot y, \dot v, \dot\theta]^T", "F_ddot": r"\ddot F", "state": r"[x, y, \theta, v]^T",
    "inputs": r"[\bar u, \omega]^T", "rows": r"[F; \dot F; \ddot F]", "F1": "F_1^d(t)", "F2": "F_2^d(t)",
    "laws": r"[\delta_1, \delta_2]^T", "error acceleration": r"[\ddot e_1, \ddot e_2]^T",
    "error dynamics": r"0 = ", "eq 57": r"e\,(57)", "eq 59": r"e\,(59)", "e": r"[e_x, e_y, e_\theta]^T",
    "follower 1": r"F^{f1}_{ref}", "follower 2": r"F^{f2}_{ref}", "commands": r"[v_i, \omega_i]^T",
    "outer": "S^T", "bracket terms": r"\text{bracket adds}", "v_dot": r"\dot v", "omega_dot": r"\dot\omega",
}


def tex(obj: Any) -> str:
    """LaTeX of a SymPy object (or tuple of ``(lhs, rhs)`` pairs) in the text's notation."""
    if isinstance(obj, tuple):
        if obj and all(isinstance(p, tuple) and len(p) == 2 for p in obj):
            return r",\; ".join(f"{tex(a)} = {tex(b_)}" for a, b_ in obj)
        return r",\; ".join(tex(o) for o in obj)
    if isinstance(obj, str):
        return obj
    return sp.latex(obj, symbol_names=_NAMES, mat_delim="", mat_str="bmatrix")


def tex_parts(parts: dict[str, Any]) -> str:
    """``label = value`` for each part, comma separated."""
    out = []
    for key, value in parts.items():
        label = LABELS.get(key, r"\text{" + key + "}")
        body = tex(value)
        out.append(f"{label} = {body}" if label and not label.endswith("= ") else f"{label}{body}")
    return r",\quad ".join(out)


def plain(obj: Any) -> str:
    """Plain-text form of a SymPy object for ``detail``."""
    if isinstance(obj, sp.MatrixBase):
        return "[" + "; ".join(", ".join(sp.sstr(e) for e in obj.row(i)) for i in range(obj.rows)) + "]"
    return sp.sstr(obj)
