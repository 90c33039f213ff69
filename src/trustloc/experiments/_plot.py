"""Figure endings shared by the experiments' ``plot`` methods (:mod:`trustloc.style`)."""

from __future__ import annotations

from pathlib import Path


def finish_axes(ax, xlabel: str, ylabel: str, title: str | None = None, *,
                legend: float | None = 7, **legend_kw) -> None:
    """Label ``ax`` (x, y, optional title) and draw its legend at font size ``legend``
    (``None``: no legend); ``legend_kw`` (e.g. ``handles``, ``labels``, ``loc``) go to
    :meth:`matplotlib.axes.Axes.legend`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    if legend is not None:
        handles, labels = legend_kw.pop("handles", None), legend_kw.pop("labels", None)
        args = () if handles is None else (handles, labels)
        ax.legend(*args, fontsize=legend, **legend_kw)


def save_figure(fig, out_dir, stem: str) -> list[Path]:
    """Lay ``fig`` out tightly and write it (:func:`trustloc.style.save`); the one-item
    list of paths that ``plot`` returns."""
    from .. import style

    fig.tight_layout()
    return [style.save(fig, out_dir, stem)]
