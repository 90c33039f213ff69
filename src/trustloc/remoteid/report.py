"""Outputs of ``trustloc remoteid``: CSV files, the JSON summary, the demo figure."""

from __future__ import annotations

import csv
import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from ..io.outputs import csv_cell
from .decode import MESSAGE_COLUMNS, MSG_TYPES, TRANSPORTS

__all__ = ["write_messages_csv", "write_rows_csv", "write_measurements", "decode_summary",
           "rssi_stats", "reputation_series", "jsonable", "plot_demo", "text_summary"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return csv_cell(v)     # an id from the air never reaches a spreadsheet as a formula


def write_messages_csv(rows, path) -> Path:
    """``messages.csv``: :data:`~trustloc.remoteid.decode.MESSAGE_COLUMNS`, one row per
    message occurrence; unknown or absent values are blank cells."""
    p = Path(path)
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(MESSAGE_COLUMNS)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in MESSAGE_COLUMNS])
    return p


def write_rows_csv(rows, path, columns=None) -> Path:
    """A list of same-keyed dicts as CSV (header ``columns``, else from the first row;
    no rows and no columns: an empty file)."""
    p = Path(path)
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        if rows or columns:
            cols = list(columns or rows[0])
            w.writerow(cols)
            for r in rows:
                w.writerow([_cell(r[c]) for c in cols])
    return p


def write_measurements(log, path) -> Path:
    """The Location claims as a trustloc measurement log (``trustloc.io.log.write_log``);
    a header-only file when no message was usable."""
    from ..io.log import write_log

    p = Path(path)
    if log is None:
        p.write_text("t_s,target_id,anchor_id,lat_deg,lon_deg,alt_m,rssi_dbm,anchor_sigma_m\n")
        return p
    return write_log(log, p)


def rssi_stats(values) -> dict:
    """n, min, max, median, mean, std, 5th and 95th percentiles (dBm) of finite values."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n_frames": 0}
    return {"n_frames": int(a.size), "min": float(a.min()), "max": float(a.max()),
            "median": float(np.median(a)), "mean": round(float(a.mean()), 3),
            "std": round(float(a.std(ddof=1)) if a.size > 1 else 0.0, 3),
            "p05": float(np.percentile(a, 5)), "p95": float(np.percentile(a, 95))}


def _messages_block(rows) -> dict:
    by_tr: dict = defaultdict(Counter)
    senders: dict = {}
    frames_rssi: dict = defaultdict(dict)
    loc = Counter()
    for r in rows:
        by_tr[r["transport"]][r["msg_type"]] += 1
        s = senders.setdefault(r["sender_id"], {"uas_id": r["uas_id"], "messages": 0,
                                                "transports": Counter(),
                                                "msg_types": Counter()})
        s["messages"] += 1
        s["transports"][r["transport"]] += 1
        s["msg_types"][r["msg_type"]] += 1
        frames_rssi[r["transport"]][(r["capture"], r["frame"])] = r["rssi_dbm"]
        if r["msg_type"] == "location":
            loc["messages"] += 1
            fix = r["lat_deg"] is not None and math.isfinite(r["lat_deg"])
            loc["with_fix" if fix else "without_fix"] += 1
    per_type = Counter()
    for c in by_tr.values():
        per_type.update(c)
    all_frames = {k: v for d in frames_rssi.values() for k, v in d.items()}
    t = [r["t_s"] for r in rows]
    return {
        "messages_total": len(rows),
        "messages_per_type": {m: per_type.get(m, 0) for m in MSG_TYPES.values()},
        "messages_per_transport": {tr: {m: by_tr[tr].get(m, 0) for m in MSG_TYPES.values()}
                                   for tr in TRANSPORTS if tr in by_tr},
        "senders": {k: {**v, "transports": dict(v["transports"]),
                        "msg_types": dict(v["msg_types"])} for k, v in senders.items()},
        "location": {"messages": loc["messages"], "with_fix": loc["with_fix"],
                     "without_fix": loc["without_fix"]},
        "rssi_dbm": {"all": rssi_stats(all_frames.values()),
                     **{tr: rssi_stats(d.values()) for tr, d in frames_rssi.items()}},
        "time_s": {"first": min(t), "last": max(t), "span": max(t) - min(t)} if t else {},
    }


def decode_summary(decoded) -> dict:
    """The ``summary.json`` decode part: per capture and in total."""
    caps = {}
    tot_frames = Counter()
    tot_skip = Counter()
    tot_msg_skip = Counter()
    all_rows = []
    for d in decoded:
        s = d.stats
        caps[s.capture] = {
            "frames_read": s.frames_read, "frames_with_odid": s.frames_with_odid,
            "frames_skipped": dict(s.frames_skipped), "message_skipped": dict(s.message_skipped),
            "empty_packs": s.empty_packs, "cut_frames": s.cut_frames,
            "unreadable_tail": s.unreadable_tail,
            "linktypes": {str(k): v for k, v in s.linktypes.items()},
            **_messages_block(d.rows)}
        tot_frames["frames_read"] += s.frames_read
        tot_frames["frames_with_odid"] += s.frames_with_odid
        tot_skip.update(s.frames_skipped)
        tot_msg_skip.update(s.message_skipped)
        all_rows.extend(d.rows)
    return {"captures": caps,
            "totals": {**dict(tot_frames), "frames_skipped": dict(tot_skip),
                       "message_skipped": dict(tot_msg_skip), **_messages_block(all_rows)}}


def reputation_series(res) -> dict:
    """A :class:`~trustloc.remoteid.screen.Screening`'s reputation over time, as lists."""
    heard = np.cumsum(res.evaluated, axis=0) > 0
    out = {"epoch_t_s": res.epoch_t_s.tolist(), "receivers": list(res.receivers),
           "senders": list(res.senders), "reputation": {}}
    for n, s in enumerate(res.senders):
        out["reputation"][s] = {r: [float(x) if h else None for x, h in
                                    zip(res.reputation[:, b, n], heard[:, b, n])]
                                for b, r in enumerate(res.receivers)}
    return out


def jsonable(x):
    """Plain JSON types (arrays to lists, NaN to None, tuples to lists)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def plot_demo(demo: dict, path, *, dpi: int = 110) -> Path:
    """The SYNTHETIC demo figure: geometry, and reputation over time per receiver for the
    honest and the spoofed sender in the ghost and circle scenarios (run 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .screen import SPOOFER_ID

    geo = demo["geometry"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    res = demo["runs"]["ghost"]
    honest = [s for s in res.senders if s != SPOOFER_ID][0]
    rx = np.asarray(geo["receivers_enu_m"])
    hs = [r for r in res.rows if r["sender_id"] == honest and r["receiver_id"].endswith("rx0")]
    gs = [r for r in res.rows if r["sender_id"] == SPOOFER_ID and r["receiver_id"].endswith("rx0")]
    cs = [r for r in demo["runs"]["circle"].rows
          if r["sender_id"] == SPOOFER_ID and r["receiver_id"].endswith("rx0")]
    ax.plot([r["claim_e_m"] for r in hs], [r["claim_n_m"] for r in hs], "o-", ms=3,
            label="honest claims (decoded)")
    ax.plot([r["claim_e_m"] for r in gs], [r["claim_n_m"] for r in gs], "s--", ms=3,
            label="spoofer claims: ghost")
    ax.plot([r["claim_e_m"] for r in cs], [r["claim_n_m"] for r in cs], "^:", ms=3,
            label="spoofer claims: circle (rx0)")
    sp = np.asarray(geo["spoofer_true_enu_m"])
    ax.plot(sp[0], sp[1], "kx", ms=9, mew=2, label="spoofer true position")
    ax.plot(rx[:, 0], rx[:, 1], "rv", ms=9, label="receivers")
    for b, p in enumerate(rx):
        ax.annotate(f"rx{b}", p[:2], textcoords="offset points", xytext=(5, 5))
    th = np.linspace(0, 2 * np.pi, 200)
    rad = float(np.linalg.norm(sp - rx[0]))
    ax.plot(rx[0, 0] + rad * np.cos(th), rx[0, 1] + rad * np.sin(th), color="0.7", lw=0.8,
            label="rx0's RSSI-range sphere (ground section)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("SYNTHETIC geometry (claims from the capture)")
    ax.legend(fontsize=7, loc="best")
    for ax, scen in zip(axes[1:], ("ghost", "circle")):
        res = demo["runs"][scen]
        t = res.epoch_t_s - res.epoch_t_s[0] + (res.epoch_t_s[1] - res.epoch_t_s[0]
                                                 if len(res.epoch_t_s) > 1 else 0.0)
        heard = np.cumsum(res.evaluated, axis=0) > 0
        for n, s in enumerate(res.senders):
            style = "--" if s == SPOOFER_ID else "-"
            name = "spoofer" if s == SPOOFER_ID else "honest"
            for b, r in enumerate(res.receivers):
                y = np.where(heard[:, b, n], res.reputation[:, b, n], np.nan)
                ax.step(t, y, style, where="post", color=f"C{b}",
                        label=f"{name} @ {r.split(':')[-1]}")
        st = demo["statistics"][scen]
        h, sp_ = st["honest"], st["spoofer"]
        ax.set_title(f"SYNTHETIC '{scen}' spoof: TAD reputation (run 0)\nmean over "
                     f"{h['runs']} runs: honest {h['sender_reputation_mean']:.2f}, "
                     f"spoofer {sp_['sender_reputation_mean']:.2f}", fontsize=9)
        ax.set_xlabel("time since first claim (s)")
        ax.set_ylabel("reputation")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=7, ncol=2, loc="center right")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=dpi)
    plt.close(fig)
    return p


def text_summary(summary: dict) -> str:
    """A few lines for the terminal."""
    lines = []
    for name, c in summary["captures"].items():
        skipped = ", ".join(f"{k} {v}" for k, v in c["frames_skipped"].items()) or "none"
        per = "; ".join(f"{tr}: " + ", ".join(f"{m} {n}" for m, n in d.items() if n)
                        for tr, d in c["messages_per_transport"].items())
        rs = c["rssi_dbm"]["all"]
        rr = f"RSSI {rs['min']:.0f}..{rs['max']:.0f} dBm" if rs.get("n_frames") else "no RSSI"
        lines.append(f"{name}: {c['frames_read']} frames, {c['frames_with_odid']} with Open "
                     f"Drone ID (skipped: {skipped}); {per or 'no messages'}; {rr}")
        if c.get("unreadable_tail"):
            lines.append(f"{name}: WARNING: read up to an unreadable tail "
                         f"({c['unreadable_tail']}); the frames after it are not counted")
    m = summary.get("measurements", {})
    lines.append(f"measurements.csv: {m.get('rows', 0)} Location claims of "
                 f"{m.get('location_messages', 0)} (no fix {m.get('skipped_no_fix', 0)})")
    if "screening" in summary and "senders" in summary["screening"]:
        for s, v in summary["screening"]["senders"].items():
            lines.append(f"screening {s}: final reputation {v['reputation_final']}")
    for s, v in summary.get("verdicts", {}).get("senders", {}).items():
        if v["flags"]:
            flags = ", ".join(f"{k} x{f['count']}" for k, f in v["flags"].items())
            lines.append(f"verdicts {s}: flagged ({flags}; reasons in verdicts.csv)")
    if "synthetic_demo" in summary:
        st = summary["synthetic_demo"]["statistics"]
        for scen, v in st.items():
            lines.append(f"SYNTHETIC demo '{scen}': mean reputation honest "
                         f"{v['honest']['sender_reputation_mean']:.2f}, spoofer "
                         f"{v['spoofer']['sender_reputation_mean']:.2f}")
    return "\n".join(lines)
