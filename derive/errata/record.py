"""The errata record: verdicts and claim results as plain data (no SymPy).

``generated/errata.json`` is :func:`to_record` of the symbolic stage; the review stage
loads it (:func:`from_record`), fills in what it measures, and renders the complete errata
with :mod:`derive.errata.report`. Layout of the record::

    {"verdicts": [{ref, verdict, quote, line, printed, derived, difference, detail,
                   consequence, rules, measured_by_review}, ...],
     "claims":   [{key, where, line, quote, status, measured}, ...],
     "notation": [{rule, text, read_as}, ...]}

``measured_by_review`` marks a verdict whose consequence (or, for Table 6, the verdict
itself) needs a simulation or an integration; a claim with ``status`` ``null`` is measured
by the review stage.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

MATCHES, DIFFERS, NOT_COMPARABLE = "matches", "differs", "not comparable"
#: claim statuses
REPRODUCED, NOT_REPRODUCED, UNTESTABLE = "reproduced", "not reproduced", "untestable as stated"
#: a sentence with two readings, one reproduced and one not
AMBIGUOUS = "ambiguous"


@dataclass(frozen=True)
class Verdict:
    """The computed verdict on one printed item."""

    ref: str
    verdict: str
    quote: str
    line: int
    printed: str
    derived: str
    detail: str
    consequence: str = ""
    rules: tuple[str, ...] = ()
    difference: str = ""
    measured_by_review: bool = False

    def as_json(self) -> dict[str, str]:
        """The public entry ``{ref, verdict, printed, derived, detail}`` (consequence appended to detail)."""
        detail = self.detail if not self.consequence else f"{self.detail} Consequence: {self.consequence}"
        return {"ref": self.ref, "verdict": self.verdict, "printed": self.printed, "derived": self.derived,
                "detail": detail}


@dataclass(frozen=True)
class ClaimResult:
    """A testable sentence of chapters 3-6 and what this toolkit measures (``status`` None: not yet)."""

    key: str
    where: str
    line: int
    quote: str
    status: str | None
    measured: str | None


def to_record(verdicts: tuple[Verdict, ...], claims: tuple[ClaimResult, ...],
              notation: dict[str, tuple[str, str]]) -> dict[str, Any]:
    """The record as JSON-ready data."""
    return {
        "verdicts": [{**asdict(v_), "rules": list(v_.rules)} for v_ in verdicts],
        "claims": [asdict(c_) for c_ in claims],
        "notation": [{"rule": k, "text": a, "read_as": b_} for k, (a, b_) in notation.items()],
    }


def from_record(data: dict[str, Any]) -> tuple[tuple[Verdict, ...], tuple[ClaimResult, ...], dict]:
    """Inverse of :func:`to_record`."""
    verdicts = tuple(Verdict(**{**v_, "rules": tuple(v_["rules"])}) for v_ in data["verdicts"])
    claims = tuple(ClaimResult(**c_) for c_ in data["claims"])
    notation = {n["rule"]: (n["text"], n["read_as"]) for n in data["notation"]}
    return verdicts, claims, notation
