"""Figures of a sweep: a line over one swept parameter, a heatmap over two (matplotlib's
object API, no pyplot state)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

_LABELS = {
    "overshoot": "overshoot (%)",
    "settling": "2 % settling time (s)",
    "iae": "IAE (deg s)",
    "P": "P (deg$^2$)",
}


def plot_sweep(df, params: Sequence[str], metric: str, path: str, title: str | None = None):
    """Writes a line plot (one parameter) or a heatmap (two: the first on y, the second on x)
    of ``metric`` over the sweep ``df`` to ``path`` (format from the extension)."""
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    label = _LABELS.get(metric, metric)
    if len(params) == 1:
        x = params[0]
        d = df.sort_values(x)
        ax.plot(d[x].to_numpy(float), d[metric].to_numpy(float), "o-")
        ax.set_xlabel(x)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    elif len(params) == 2:
        py, px = params
        table = df.pivot_table(index=py, columns=px, values=metric, aggfunc="first", dropna=False)
        table = table.sort_index().sort_index(axis=1)
        z = np.ma.masked_invalid(table.to_numpy(float))
        cmap = mpl.colormaps["viridis"].with_extremes(bad="0.75")
        xs, ys = table.columns.to_numpy(float), table.index.to_numpy(float)
        im = ax.imshow(z, origin="lower", aspect="auto", cmap=cmap, interpolation="nearest")
        ax.set_xticks(range(len(xs)), [f"{v:.4g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.4g}" for v in ys])
        if z.size <= 150:
            finite = z.compressed()
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(z.shape[0]):
                for j in range(z.shape[1]):
                    v = z[i, j]
                    txt = "-" if np.ma.is_masked(v) else f"{v:.3g}"
                    dark = (not np.ma.is_masked(v)) and v < mid
                    ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                            color="w" if dark else "k")
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        fig.colorbar(im, ax=ax, label=label)
    else:
        raise ValueError(f"a plot needs 1 or 2 swept parameters, got {len(params)}")
    if title:
        ax.set_title(title)
    fig.savefig(path, dpi=120)
    return path
