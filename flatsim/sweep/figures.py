"""Figures: one per study, the metric against the varied parameter per controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flatsim.sweep.analysis import by_value, compared, num_text, numeric_vary, shown, spread, study_rows
from flatsim.sweep.spec import Study, Sweep
from flatsim.sweep.summary import metric_label


def study_figure(sweep: Sweep, study: Study, rows: list[dict], path: Path) -> bool:
    """Metric against the study's parameter, one line per controller (median over repeats
    of the worst follower) with a band spanning every follower and repeat; the criteria
    thresholds dashed. False (nothing drawn) without a numeric parameter."""
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from flatsim.plots import STYLE

    vary = numeric_vary(study)
    rows = study_rows(rows, study)
    if vary is None or not rows:
        return False
    metrics = shown(sweep, study)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.8), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        band = spread(rows, metric)
        for k, ctrl in enumerate(compared(sweep, rows)):
            style = STYLE.get(ctrl, {"color": f"C{k}", "label": ctrl})
            groups = by_value(rows, study, vary, metric, ctrl)
            runs_at: dict[float, list[int]] = {}
            for r in rows:
                if r["controller"] == ctrl:
                    runs_at.setdefault(float(r[vary.name]), [])
                    if int(r["run"]) not in runs_at[float(r[vary.name])]:
                        runs_at[float(r[vary.name])].append(int(r["run"]))
            xs = [x for x, _ in groups]
            med = [np.median([v for v in vals if v is not None]) if any(v is not None for v in vals) else np.nan
                   for _, vals in groups]
            lo = [min((band[(i, ctrl)][0] for i in runs_at[x] if (i, ctrl) in band), default=np.nan) for x in xs]
            hi = [max((band[(i, ctrl)][1] for i in runs_at[x] if (i, ctrl) in band), default=np.nan) for x in xs]
            if study.draws is not None and len(xs) > 12:
                ax.plot(xs, med, "o", ms=3, color=style["color"], label=style["label"], alpha=0.8)
            else:
                ax.plot(xs, med, "o-", ms=3, color=style["color"], label=style["label"])
                ax.fill_between(xs, lo, hi, color=style["color"], alpha=0.18, linewidth=0)
            failed = [x for x, vals in groups if any(v is None for v in vals)]
            if failed:
                ax.plot(failed, [np.nanmax(hi + med + [0.0]) or 1.0] * len(failed), "x", color=style["color"],
                        ms=7, label=f"{style['label']}: failed/diverged")
        for c in study.criteria:
            if c.metric == metric:
                ax.axhline(c.threshold, color="k", ls="--", lw=0.8, label=c.label or f"threshold {c.threshold:g}")
        values = [v for v in (*[b[0] for b in band.values()], *[b[1] for b in band.values()]) if v and v > 0]
        if "error" in metric and values and max(values) / min(values) > 100:
            ax.set_yscale("log")
        xs_all = sorted({float(r[vary.name]) for r in rows})
        if min(xs_all) > 0 and max(xs_all) / min(xs_all) >= 20:
            ax.set_xscale("log")
            ax.set_xticks(xs_all, [num_text(x) for x in xs_all], fontsize=7)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(vary.label)
        ax.set_ylabel(metric_label(metric))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{sweep.name}: {study.name}", fontsize=10)
    fig.tight_layout()
    from flatsim.io import write_atomic as _write

    _write(path, lambda p: fig.savefig(p, dpi=90, format="png"))
    plt.close(fig)
    return True
