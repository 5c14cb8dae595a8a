"""Every symbolic verdict and claim in the order of the text, and the files of the symbolic stage."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

from derive import printed as pr
from derive.errata import error_checks as ec
from derive.errata import flatness_checks as fc
from derive.errata import formation_checks as rc
from derive.errata import model_checks as mc
from derive.errata import table_checks as tc
from derive.errata.claims import claims
from derive.errata.printed_models import printed_model_module
from derive.errata.record import ClaimResult, Verdict, to_record
from derive.errata.report import SYMBOLIC, errata_markdown, record_json

CHECKS: tuple[Callable[[], Verdict], ...] = (
    mc.check_eq_1, mc.check_eq_2, mc.check_eqs_3_5, mc.check_eqs_6_8, mc.check_eq_9, mc.check_eq_10,
    mc.check_eq_11, mc.check_eq_13, mc.check_eq_18, mc.check_eq_19, mc.check_eq_23, mc.check_eq_24,
    rc.check_eq_27, rc.check_eq_28, rc.check_eqs_27_28, rc.check_eq_29, rc.check_eq_30,
    fc.check_eq_36, fc.check_eq_37, fc.check_eq_38, fc.check_eq_39, fc.check_eq_40, fc.check_eq_47, fc.check_eq_48,
    fc.check_eqs_51_56, ec.check_eqs_57_59, ec.check_eq_59, rc.check_eqs_60_61, ec.check_eq_62, fc.check_eqs_63_66,
    ec.check_eq_68, tc.check_table_3, tc.check_table_4, tc.check_table_5, tc.check_table_6,
)


@cache
def verdicts() -> tuple[Verdict, ...]:
    """Every verdict, in the order of the text (equations, then tables)."""
    return tuple(check() for check in CHECKS)


@cache
def symbolic_claims() -> tuple[ClaimResult, ...]:
    """Every claim of chapters 3-6; those that need a simulation are left to the review stage."""
    return claims()


def errata_files() -> dict[str, str]:
    """``ERRATA.md``, ``errata.json`` (the record the review stage reads) and ``printed_model.py``."""
    items, claim_results = verdicts(), symbolic_claims()
    return {
        "ERRATA.md": errata_markdown(items, claim_results, pr.NOTATION, SYMBOLIC),
        "errata.json": record_json(to_record(items, claim_results, pr.NOTATION)),
        "printed_model.py": printed_model_module(),
    }
