"""The paper's claims about ``ranging-error`` (fig:RSSImean2, fig:RSSI100)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "ranging-error"


@claim(EXP, "range-error-spread-grows-with-distance")
def _rng_std_grows(ev):
    a, b, c = (ev.get(k) for k in ("error_std_at_10m", "error_std_at_50m", "error_std_at_100m"))
    ok = a < b < c
    return Verdict(HOLDS if ok else NOT_HOLD,
                   f"std {a:.2f} / {b:.2f} / {c:.2f} m at 10 / 50 / 100 m", c - a)


@claim(EXP, "range-error-zero-mean")
def _rng_zero_mean(ev):
    mean, std = ev.get("error_mean_per_m"), ev.get("error_std_per_m")
    r = abs(mean) / std
    status = ladder(holds=r < 0.1, partly=r < 0.3)
    return Verdict(status, f"mean {100 * mean:+.2f} % of d against a std of {100 * std:.2f} % "
                           f"of d (|mean|/std = {r:.2f}; tolerance 0.1)", r)


@comparison_table(EXP)
def _rng_table(s):
    return [
        Comparison("range-error std per metre (paper column: the log-normal closed form of "
                   "eq:pathloss with tab:pathpara)", "eq:pathloss",
                   get(s, "closed_form_std_per_m"), get(s, "error_std_per_m")),
        Comparison("range-error mean per metre", "fig:RSSI100", 0.0, get(s, "error_mean_per_m")),
        Comparison("mean RSSI at 50 m (eq:pathloss's log read as ln, ranging.log_base: "
                   "not a physical level; only the range error it implies is used)",
                   "tab:pathpara", "not printed", get(s, "rssi_mean_at_50m_dbm"), "dBm"),
    ]
