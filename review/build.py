"""Assemble the complete errata from the symbolic record, write them atomically, compare with a folder."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from derive.errata.record import Verdict, from_record
from derive.errata.report import COMPLETE, errata_json, errata_markdown
from flatsim.io import write_text
from review import claims
from review.consequences import CONSEQUENCES
from review.table6 import check_table_6

ROOT = Path(__file__).resolve().parent.parent
#: the symbolic stage's record (``make derive``)
RECORD = ROOT / "generated" / "errata.json"
#: where the review writes
OUT = ROOT / "docs"


def complete_verdict(v_: Verdict) -> Verdict:
    """``v_`` with what the symbolic stage left to the review measured."""
    if not v_.measured_by_review:
        return v_
    if v_.ref == "table 6":
        return check_table_6(v_)
    if v_.ref not in CONSEQUENCES:
        raise KeyError(f"review: no measurement for {v_.ref!r}, marked measured_by_review in {RECORD}")
    return replace(v_, consequence=CONSEQUENCES[v_.ref]())


def render(record: Path = RECORD) -> dict[str, str]:
    """The review's files as ``{name: text}``: ``ERRATA.md`` and ``errata.json``."""
    verdicts, claim_results, notation = from_record(json.loads(record.read_text()))
    done = tuple(complete_verdict(v_) for v_ in verdicts)
    by_ref = {v_.ref: v_ for v_ in done}
    done_claims = tuple(claims.complete(c_, by_ref) for c_ in claim_results)
    return {"ERRATA.md": errata_markdown(done, done_claims, notation, COMPLETE), "errata.json": errata_json(done)}


def write(files: dict[str, str], out: Path = OUT) -> None:
    """Write each file atomically."""
    for name, text in files.items():
        write_text(out / name, text)


def compare(files: dict[str, str], out: Path = OUT) -> list[str]:
    """Differences between ``files`` and ``out``, one message per stale or missing file."""
    problems = []
    for name, text in files.items():
        path = out / name
        if not path.exists():
            problems.append(f"{path} is missing: run `make review`")
        elif path.read_text() != text:
            problems.append(f"{path} is stale (differs from what the review measures now): run `make review`")
    return problems
