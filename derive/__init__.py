"""Symbolic derivation of the differential-drive robot model and its flatness maps.

Each module is one concept of the dissertation "Flatness based cooperative control of
multiple mobile robotic systems" (chapters 3 and 4):

- :mod:`derive.symbols`    the symbols of the text and time differentiation on jets;
- :mod:`derive.lagrangian` Euler-Lagrange model with the no-side-slip constraint (eqs 1-13);
- :mod:`derive.projection` null-space projection to the reduced model (eqs 14-24);
- :mod:`derive.flatness`   flat outputs ``F = (x, y)`` and the flatness diffeomorphism
  (eqs 35-40, and its extension to the torque model);
- :mod:`derive.formation`  leader-follower reference geometry (eqs 27-30, 60-61);
- :mod:`derive.emit`       code emission (NumPy, CasADi, Markdown, manifest);
- :mod:`derive.printed`    the dissertation's equations and tables as printed
  (:mod:`derive.claims_text`: its testable sentences);
- :mod:`derive.errata`     the symbolic verdicts on them (``generated/errata.json``, ``ERRATA.md``).

Imports SymPy, NumPy and its own modules only, never :mod:`flatsim` (a test enforces it).
Run ``make derive`` (``python -m derive``) to rebuild ``generated/``; the measured half of
the errata is the review stage's (``make review``).
"""
