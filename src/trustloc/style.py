"""One figure style for every trustloc figure: readable in greyscale, PNG and SVG, units.

Every experiment's ``plot`` draws with this module::

    from .. import style

    fig, ax = style.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(x, y, label="TAD", **style.series(0))
    style.draw_crlb(ax[1], x, crlb_rmse, label="√CRLB")
    style.mark_paper(ax[0], 1.47, label="paper: MAGD 1.47 m")
    return [style.save(fig, out_dir, "magd_step_size")]

* The series cycle varies colour, line style and marker together, so two curves stay apart
  when printed in greyscale (the colours are the Okabe–Ito palette, whose lightness also
  differs between neighbours).
* The Cramér–Rao bound is always a thick black dash-dot line (:func:`draw_crlb`); a value
  the paper prints is always a grey dotted line with a hollow diamond at its end
  (:func:`mark_paper`), so the reader can tell ours from the paper's at a glance.
* :func:`save` writes ``<stem>.png`` (for the report, 120 dpi) and ``<stem>.svg`` (for
  print) and closes the figure.

The style is applied between :func:`subplots` and :func:`save` only (the previous
``rcParams`` are restored by :func:`save`), so plotting a trustloc figure in a notebook does
not change the look of the user's other figures.
"""

from __future__ import annotations

from pathlib import Path

from .errors import bad_param

#: Okabe–Ito colour-blind-safe palette, reordered so neighbours differ in lightness
COLORS: tuple[str, ...] = ("#000000", "#D55E00", "#0072B2", "#E69F00", "#009E73",
                           "#CC79A7", "#56B4E9", "#7F7F7F")
#: line styles of the cycle (solid, dashed, dotted, dash-dot and two custom dashes)
LINESTYLES: tuple = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 2)),
                     (0, (8, 2)), (0, (3, 1, 1, 1)))
#: markers of the cycle (filled and hollow shapes that differ in outline)
MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X", "*")

#: colour, line style of the bound curves and of the paper's values
CRLB_STYLE = {"color": "black", "ls": "-.", "lw": 2.0, "marker": "none"}
PAPER_STYLE = {"color": "0.45", "ls": ":", "lw": 1.6}

RC: dict = {
    "figure.dpi": 100,
    "savefig.dpi": 120,
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "legend.fontsize": 7.5,
    "legend.framealpha": 0.9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "lines.markersize": 4,
    "errorbar.capsize": 2,
    "svg.fonttype": "none",  # text stays text in the SVG (searchable, small)
    "svg.hashsalt": "trustloc",  # stable ids: the same figure gives the same SVG
    "axes.spines.top": False,
    "axes.spines.right": False,
}


def series(i: int) -> dict:
    """Keyword arguments (``color``, ``ls``, ``marker``) of series ``i`` of the cycle.

    Use it for every curve of a figure: ``ax.plot(x, y, **series(2), label=...)``. After
    ``len(COLORS)`` series the colours repeat with other line styles and markers, so series
    ``i`` and ``i + len(COLORS)`` still differ (a plug-in's column beside the eight built-in
    detectors gets a style of its own). Series past ``len(COLORS)²`` repeat.
    """
    n = len(COLORS)
    lap = (i // n) % n
    return {"color": COLORS[i % n], "ls": LINESTYLES[(i + lap) % len(LINESTYLES)],
            "marker": MARKERS[(i + 3 * lap) % len(MARKERS)]}


def _cycler():
    from cycler import cycler

    return (cycler(color=list(COLORS)) + cycler(linestyle=list(LINESTYLES))
            + cycler(marker=list(MARKERS)))


def subplots(*args, **kwargs):
    """``matplotlib.pyplot.subplots`` under the trustloc style (Agg backend).

    The style stays in force until :func:`save` closes the figure. Takes and returns what
    ``plt.subplots`` does.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    previous = {k: matplotlib.rcParams[k] for k in (*RC, "axes.prop_cycle")}
    matplotlib.rcParams.update(RC)
    matplotlib.rcParams["axes.prop_cycle"] = _cycler()
    fig, axes = plt.subplots(*args, **kwargs)
    fig._trustloc_previous_rc = previous  # restored by save()
    return fig, axes


def draw_crlb(ax, x, y, *, label: str = "√CRLB (m)", **kwargs):
    """Draw a Cramér–Rao bound curve in the one style every figure uses for it.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    x, y : array_like
        Abscissa and the bound (in the axis' unit: an RMSE bound in m, or a CRLB in m²).
    label : str
        Legend entry.
    **kwargs
        Override the style (e.g. ``ls="--"`` for a second bound in the same panel).
    """
    kw = {**CRLB_STYLE, **kwargs}
    return ax.plot(x, y, label=label, **kw)[0]


def mark_paper(ax, value: float, *, label: str | None = None, axis: str = "y",
               span: tuple[float, float] | None = None):
    """Mark a value the paper prints: a grey dotted line with a hollow diamond at its end.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    value : float
        The paper's value, in the axis' unit.
    label : str, optional
        Legend entry, e.g. ``"paper: 1.47 m (tab:simuMAGD)"``.
    axis : {"y", "x"}
        ``"y"``: a horizontal line at ``y = value``; ``"x"``: a vertical line.
    span : (float, float), optional
        Draw the line only over this range of the other axis (default: the whole axis).
    """
    if axis not in ("x", "y"):

        raise bad_param("mark_paper", "axis", "'x' or 'y'", axis)
    if span is None:
        line = (ax.axhline if axis == "y" else ax.axvline)(value, label=label, **PAPER_STYLE)
        pos = 1.0
        if axis == "y":
            ax.plot([pos], [value], marker="D", mfc="white", mec=PAPER_STYLE["color"],
                    ms=6, transform=ax.get_yaxis_transform(), clip_on=False, ls="none")
        else:
            ax.plot([value], [pos], marker="D", mfc="white", mec=PAPER_STYLE["color"],
                    ms=6, transform=ax.get_xaxis_transform(), clip_on=False, ls="none")
        return line
    a, b = span
    xs, ys = ((a, b), (value, value)) if axis == "y" else ((value, value), (a, b))
    line = ax.plot(xs, ys, label=label, marker="none", **PAPER_STYLE)[0]
    ax.plot([xs[1]], [ys[1]], marker="D", mfc="white", mec=PAPER_STYLE["color"], ms=6,
            ls="none")
    return line


def mark_paper_points(ax, x, y, *, label: str | None = "paper (printed values)"):
    """Mark several values the paper prints (e.g. a table row over a swept parameter).

    Hollow grey diamonds joined by a dotted grey line.
    """
    return ax.plot(x, y, marker="D", mfc="white", mec=PAPER_STYLE["color"], ms=5,
                   label=label, **PAPER_STYLE)[0]


def save(fig, out_dir, stem: str, *, svg: bool = True) -> Path:
    """Write ``<out_dir>/<stem>.png`` (and ``.svg``), close the figure, restore the rc.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure made by :func:`subplots`.
    out_dir : str or Path
        Folder (created if missing).
    stem : str
        File name without extension.
    svg : bool
        Also write the SVG (vector, for print).

    Returns
    -------
    Path
        The PNG's path (what an experiment's ``plot`` returns; the SVG lies beside it).
    """
    import matplotlib
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / f"{stem}.png"
    try:
        fig.savefig(png, metadata={"Software": None})
        if svg:
            fig.savefig(out_dir / f"{stem}.svg", metadata={"Date": None, "Creator": None})
    finally:
        plt.close(fig)
        previous = getattr(fig, "_trustloc_previous_rc", None)
        if previous:
            matplotlib.rcParams.update(previous)
    return png
