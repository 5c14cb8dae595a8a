"""The review stage: the dissertation's results measured with the runtime (``make review``).

Above both ``derive`` (symbolic, SymPy) and ``flatsim`` (runtime): it reads the symbolic
verdicts that ``make derive`` wrote to ``generated/errata.json``, measures what needs a
numerical integration or a simulation, and writes the complete errata,
``docs/ERRATA.md`` and ``docs/errata.json``:

- :mod:`review.open_loop`    open-loop runs of the derived and printed models under a plan;
- :mod:`review.runs`         the thesis scenario simulated by :mod:`flatsim.simulate`;
- :mod:`review.consequences` the measured consequences of eqs 23, 24, 68 and Table 4;
- :mod:`review.table6`       Table 6 against the runs;
- :mod:`review.claims`       the claims of chapters 4-6 about closed-loop results;
- :mod:`review.build`        assembling, writing and checking the files.

Imports go one way: ``review`` -> ``flatsim`` (public modules) and the generated code,
and ``review`` -> the SymPy-free parts of ``derive.errata`` (record, numbers, report).
No SymPy is needed. ``python -m review --check`` says which file is stale.
"""
