"""Write what ``localize``/``evaluate`` produce: reputations, metrics and figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..io.outputs import csv_cell

__all__ = ["write_reputations", "write_json", "plot_track_figures", "plot_evaluation"]


def write_reputations(path, rep_rows: dict, anchor_ids) -> None:
    """``t_s, anchor_id, reputation, flagged`` — one row per evaluated link."""
    with open(path, "w") as fh:
        fh.write("t_s,anchor_id,reputation,flagged\n")
        for t, a, r, f in zip(rep_rows["t_s"], rep_rows["anchor"], rep_rows["reputation"],
                              rep_rows["flagged"]):
            fh.write(f"{float(t)!r},{_id_cell(anchor_ids[int(a)])},{float(r)!r},"
                     f"{int(bool(f))}\n")


def _id_cell(v) -> str:
    """An anchor id as a CSV cell: spreadsheet-safe (:func:`trustloc.io.outputs.csv_cell`)
    and quoted where it holds a comma or a quote."""
    import csv
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([csv_cell(v)])
    return buf.getvalue()


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    return v


def write_json(path, data: dict) -> None:
    """Strict JSON (non-finite numbers as null)."""
    Path(path).write_text(json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")


def plot_track_figures(out_dir, track_xy, truth_xy, t_err_s, err3_m, *, anchors_xy=None,
                       label: str = "trustloc") -> list[Path]:
    """Track over truth (x–y), error over time, error CDF; PNG+SVG via report.style."""
    from .. import style

    out = []
    fig, ax = style.subplots(figsize=(6.4, 5.2))
    ax.plot(truth_xy[:, 0], truth_xy[:, 1], label="truth", **style.series(0))
    ax.plot(track_xy[:, 0], track_xy[:, 1], label=label, linewidth=0.8,
            **{k: v for k, v in style.series(1).items() if k != "marker"})
    if anchors_xy is not None:
        ax.scatter(anchors_xy[:, 0], anchors_xy[:, 1], marker="^", s=60, color="#0072B2",
                   label="anchors", zorder=5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    out.append(style.save(fig, out_dir, "track"))
    fig, ax = style.subplots(figsize=(7, 3.6))
    t0 = t_err_s[0] if len(t_err_s) else 0.0
    ax.plot(np.asarray(t_err_s) - t0, err3_m, linewidth=0.8,
            **{k: v for k, v in style.series(1).items() if k != "marker"})
    ax.set_xlabel("time since first scored epoch (s)")
    ax.set_ylabel("3-D error (m)")
    out.append(style.save(fig, out_dir, "error_time"))
    fig, ax = style.subplots(figsize=(5, 3.6))
    e = np.sort(np.asarray(err3_m))
    ax.plot(e, np.arange(1, e.size + 1) / max(e.size, 1),
            **{k: v for k, v in style.series(1).items() if k != "marker"})
    ax.set_xlabel("3-D error (m)")
    ax.set_ylabel("CDF")
    out.append(style.save(fig, out_dir, "error_cdf"))
    return out


def plot_evaluation(out_dir, t_s, err3_m, est_m, ref_m) -> list[Path]:
    """``evaluate``'s figures: error over time and its CDF (``error``), the track over the
    truth in plan view and the height over time (``track_over_truth``)."""
    from .. import style

    t = np.asarray(t_s, float)
    order = np.argsort(t, kind="stable")
    t, e = t[order], np.asarray(err3_m)[order]
    est, ref = np.asarray(est_m)[order], np.asarray(ref_m)[order]
    out = []
    fig, ax = style.subplots(1, 2, figsize=(10, 3.6))
    t0 = t[0] if t.size else 0.0
    ax[0].plot(t - t0, e, linewidth=0.8, color=style.COLORS[1])
    ax[0].set_xlabel("time since first scored row (s)")
    ax[0].set_ylabel("3-D error (m)")
    es = np.sort(e)
    ax[1].plot(es, np.arange(1, es.size + 1) / max(es.size, 1), color=style.COLORS[1])
    ax[1].set_xlabel("3-D error (m)")
    ax[1].set_ylabel("CDF")
    out.append(style.save(fig, out_dir, "error"))
    fig, ax = style.subplots(1, 2, figsize=(11, 4.2))
    ax[0].plot(ref[:, 0], ref[:, 1], label="truth", color=style.COLORS[0], linewidth=1.2)
    ax[0].plot(est[:, 0], est[:, 1], label="track", color=style.COLORS[1], linewidth=0.8)
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].legend()
    ax[1].plot(t - t0, ref[:, 2], label="truth", color=style.COLORS[0], linewidth=1.2)
    ax[1].plot(t - t0, est[:, 2], label="track", color=style.COLORS[1], linewidth=0.8)
    ax[1].set_xlabel("time since first scored row (s)")
    ax[1].set_ylabel("z (m)")
    ax[1].legend()
    out.append(style.save(fig, out_dir, "track_over_truth"))
    return out
