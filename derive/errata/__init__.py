"""Machine-checked review of the dissertation, symbolic half: ``generated/errata.json`` and ``ERRATA.md``.

Each printed item transcribed in :mod:`derive.printed` is held against the derivation
(:mod:`derive.lagrangian`, :mod:`derive.projection`, :mod:`derive.flatness`,
:mod:`derive.formation`) and gets a verdict computed here, never typed by hand:

``matches``
    after :func:`derive.printed.normalise` the printed and derived forms are symbolically
    equal (``simplify(printed - derived) == 0``, confirmed at random points); numbers that
    are printed rounded (eq 48, tables) match when every printed digit is right;
``differs``
    the simplified difference is not zero; the entry gives it, a numeric counterexample at
    the Table 3 parameters, the corrected (derived) expression and its consequence;
``not comparable``
    the printed item cannot be evaluated as written (e.g. it adds matrices of different
    shapes) or is data that nothing derives; the reason is computed and stated.

Only what SymPy (and point evaluations of its expressions) decides is computed here.
Consequences that need a numerical integration or a simulation, Table 6 and the claims
about closed-loop results are measured by the review stage (``review/``, ``make review``),
which reads ``generated/errata.json`` and writes the complete ``docs/ERRATA.md``. This
package never imports :mod:`flatsim`.

Modules, one concept each: :mod:`~derive.errata.record` (verdict records, no SymPy),
:mod:`~derive.errata.numbers` (number formatting, no SymPy), :mod:`~derive.errata.report`
(Markdown and JSON rendering of a record, no SymPy; also used by the review stage),
:mod:`~derive.errata.latex`, :mod:`~derive.errata.compare` (the comparison engine),
:mod:`~derive.errata.judge` (verdict of one printed item), :mod:`~derive.errata.plans`
(the Table 4 and turning plans), the checks (:mod:`~derive.errata.model_checks`,
:mod:`~derive.errata.formation_checks`, :mod:`~derive.errata.flatness_checks`,
:mod:`~derive.errata.table_checks`), :mod:`~derive.errata.claims`,
:mod:`~derive.errata.printed_models` (the printed eqs 23-24 emitted as NumPy code for the
review stage) and :mod:`~derive.errata.collect` (everything, in the order of the text).

This ``__init__`` imports nothing, so that the review stage can import the SymPy-free
modules without SymPy.
"""
