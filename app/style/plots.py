"""PNG figures: the Table 1 bar chart and the Figure 1 Effort-against-alpha curves.

Each function returns the PNG bytes; the caller stores or writes them (the CLI writes
files, the service stores the chart with its evaluation). matplotlib is imported lazily,
with the non-interactive Agg backend, so importing the style core never loads it.
"""

from __future__ import annotations

import io

import numpy as np

from app.style.vocabulary import FACTORS

__all__ = ["table1_png", "effort_curves_png"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(plt, fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def table1_png(report: dict, *, title: str | None = None) -> bytes:
    """Grouped bars of mean test MSE (error bars: std over splits), one group per factor.

    Parameters
    ----------
    report : dict
        Output of :func:`app.style.evaluation.evaluate_protocol`.

    Returns
    -------
    bytes
        The PNG image.
    """
    plt = _pyplot()
    kinds = list(report["methods"])
    x = np.arange(len(FACTORS))
    width = 0.8 / max(len(kinds), 1)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    for n, kind in enumerate(kinds):
        m = report["methods"][kind]
        means = [m[f]["mse_mean"] for f in FACTORS]
        stds = [m[f]["mse_std"] for f in FACTORS]
        ax.bar(x + (n - (len(kinds) - 1) / 2) * width, means, width, yerr=stds, capsize=3,
               label=m.get("label", kind))  # fmt: skip
    ax.set_xticks(x, [f.capitalize() for f in FACTORS])
    ax.set_ylabel("test MSE (Effort units$^2$)")
    s = report.get("settings", {})
    ax.set_title(title or f"LMA-Effort prediction, {s.get('n_splits', '?')} random splits")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _png(plt, fig)


def effort_curves_png(curves: dict, *, labels=None, title: str | None = None) -> bytes:
    """Figure 1: predicted Flow, Weight and Time against alpha, one line per pair.

    Parameters
    ----------
    curves : dict
        ``{"alpha": (M,), "effort": (p, M, 3)}`` as from
        :func:`app.style.inversion.style_curves`.
    labels : sequence of str, optional
        One legend entry per pair.

    Returns
    -------
    bytes
        The PNG image.
    """
    plt = _pyplot()
    a = np.asarray(curves["alpha"])
    eff = np.asarray(curves["effort"])
    labels = labels or [f"pair {n + 1}" for n in range(eff.shape[0])]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), dpi=120, sharey=True)
    for f, ax in enumerate(axes):
        for p in range(eff.shape[0]):
            ax.plot(a, eff[p, :, f], label=labels[p])
        ax.axvspan(0, 1, color="0.93", zorder=0)
        ax.set_title(FACTORS[f].capitalize())
        ax.set_xlabel(r"$\alpha$")
        ax.set_ylim(-3.2, 3.2)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("predicted Effort")
    axes[-1].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _png(plt, fig)
