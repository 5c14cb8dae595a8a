"""The verdict on one printed item whose parts have derived counterparts of the same names."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from derive import printed as pr
from derive.errata.compare import compare, differing, standard_detail
from derive.errata.latex import tex_parts
from derive.errata.record import DIFFERS, MATCHES, Verdict


def normalised(ref: str) -> tuple[pr.Printed, dict[str, Any], tuple[str, ...]]:
    """The transcription of ``ref``, its normalised parts and the rules applied."""
    item = pr.by_ref(ref)
    parts, rules = pr.normalise(item)
    return item, parts, rules


def _rules_text(rules: tuple[str, ...]) -> str:
    return f" (normalised: {', '.join(rules)})" if rules else ""


def symbolic_verdict(ref: str, derived: dict[str, Any], *, printed_parts: dict[str, Any] | None = None,
                     chosen: dict | None = None, angles: tuple[str, ...] = (), note: str = "",
                     consequence: Callable[[], str] | None = None, measured: bool = False,
                     derived_tex: str | None = None, printed_tex: str | None = None) -> Verdict:
    """Verdict of a printed item whose parts have derived counterparts of the same names.

    A ``differs`` gets the consequence ``consequence()``; with ``measured`` it is left to
    the review stage (it needs an integration or a simulation).
    """
    item, parts, rules = normalised(ref)
    use = printed_parts if printed_parts is not None else parts
    cmp = compare(use, derived, chosen=chosen, angles=angles)
    if cmp.equal:
        detail = (f"Symbolically equal to the derivation{_rules_text(rules)}: simplify(printed - derived) = 0, "
                  "confirmed at 3 random points.")
        difference_tex = ""
        conseq = ""
    else:
        detail = f"Differs{_rules_text(rules)}. " + standard_detail(cmp)
        difference_tex = tex_parts({k: cmp.differences[k] for k in differing(cmp)})
        conseq = consequence() if consequence else ""
    if note:
        detail = f"{detail} {note}"
    return Verdict(ref, MATCHES if cmp.equal else DIFFERS, item.quote, item.line,
                   printed_tex if printed_tex is not None else tex_parts(item.parts),
                   derived_tex if derived_tex is not None else tex_parts(derived),
                   detail, conseq, rules, difference_tex, measured_by_review=measured and not cmp.equal)
