"""Figures (matplotlib, no pyplot state: safe in scripts, threads and headless machines)."""
from __future__ import annotations

import os
from typing import Any, Optional, Union


def tracking_figure(df: Any, title: Optional[str] = None, motors: bool = True):
    """A figure like the paper's Fig. 13 from a run frame (columns t, theta_ref, theta,
    theta_hat and optionally u_R, u_L): (a) encoder angle and reference, (b) filter angle and
    reference, (c) their difference, (d) the motor commands if present."""
    from matplotlib.figure import Figure

    has_u = motors and "u_R" in df and "u_L" in df and df["u_R"].notna().any()
    n = 4 if has_u else 3
    fig = Figure(figsize=(8, 2.2 * n), constrained_layout=True)
    axs = fig.subplots(n, 1, sharex=True)
    t = df["t"] - df["t"].iloc[0] if len(df) else df["t"]
    axs[0].plot(t, df["theta_ref"], "k--", lw=1, label=r"$\theta_{ref}$")
    axs[0].plot(t, df["theta"], "C0", lw=1.2, label=r"$\theta$ (encoder)")
    axs[0].set_ylabel("angle (deg)")
    axs[0].set_title("(a) encoder angle", loc="left", fontsize=9)
    axs[1].plot(t, df["theta_ref"], "k--", lw=1, label=r"$\theta_{ref}$")
    axs[1].plot(t, df["theta_hat"], "C1", lw=1.2, label=r"$\hat\theta$ (filter)")
    axs[1].set_ylabel("angle (deg)")
    axs[1].set_title("(b) filter angle", loc="left", fontsize=9)
    axs[2].plot(t, df["theta"] - df["theta_hat"], "C3", lw=1)
    axs[2].axhline(0, color="0.6", lw=0.8)
    axs[2].set_ylabel(r"$\theta - \hat\theta$ (deg)")
    axs[2].set_title("(c) difference", loc="left", fontsize=9)
    if has_u:
        axs[3].plot(t, df["u_R"], "C2", lw=1, label=r"$u_R$")
        axs[3].plot(t, df["u_L"], "C4", lw=1, label=r"$u_L$")
        axs[3].set_ylabel("PWM (%)")
        axs[3].set_title("(d) motor commands", loc="left", fontsize=9)
    for ax in axs:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("t (s, rig time)")
    if title:
        fig.suptitle(title)
    return fig


def save(fig: Any, path: Union[str, os.PathLike], dpi: int = 120) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi)


def plot_tracking(df: Any, path: Union[str, os.PathLike], title: Optional[str] = None, motors: bool = True):
    """Writes :func:`tracking_figure` to ``path`` (format from the suffix); returns the figure."""
    fig = tracking_figure(df, title=title, motors=motors)
    save(fig, path)
    return fig
