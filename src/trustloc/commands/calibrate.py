"""``trustloc calibrate INPUT --format hanyang-static [--log-base 10|e] --out DIR``.

Fits the path-loss model of ``eq:pathloss`` to every RSSI sample of a folder of
``<d>m.csv`` files (true distance from each name) by ordinary least squares
(:mod:`trustloc.real.calibrate`) and writes ``DIR/fit.json``, ``DIR/ranging.toml`` (a
``RangingModel`` that ``localize --ranging`` accepts) and ``DIR/residuals.png``.
"""

from __future__ import annotations


def register(sub) -> None:
    from ._options import add_output_options

    p = sub.add_parser("calibrate", help="fit the path-loss model to RSSI at known distances",
                       description="OLS fit of P_r(d) = P_r(d0) - 10 n_p log(d/d0) + "
                                   "N(0, σ_r²) with confidence intervals.")
    p.add_argument("input", metavar="INPUT", help="folder of <d>m.csv files")
    p.add_argument("--format", default="hanyang-static", choices=["hanyang-static"],
                   help="input layout (default hanyang-static)")
    p.add_argument("--log-base", default="10", choices=["10", "e"],
                   help="base of the logarithm (default 10, the dB model)")
    p.add_argument("--rssi-column", default="RSSI(dBm)", help="RSSI column name")
    p.add_argument("--range-column", default="Distance",
                   help="measured-range column, summarised beside the fit ('' none)")
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (0.95)")
    add_output_options(p, "calibrate", plot="skip the residual figure")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from pathlib import Path

    from ..data import resolve_input
    from ..io.outputs import output_folder
    from ..real.calibrate import calibrate
    from ..real.outputs import write_json

    path = str(resolve_input(args.input, args.data))    # relative: also the data folder
    cal = calibrate(path, rssi_column=args.rssi_column, range_column=args.range_column or None,
                    log_base=args.log_base, confidence=args.confidence)
    final = Path(args.out)
    with output_folder(final) as o:     # all or nothing: moved into place on success
        write_json(o / "fit.json", cal.record)
        (o / "ranging.toml").write_text(cal.ranging_toml())
        if not args.no_plot:
            _plot(cal.fit, cal.static, cal.rssi_column, o.dir)
    if not args.quiet:
        print(cal.summary(final))
    return 0


def _plot(fit, s, rssi_column, out) -> None:
    """residuals.png: samples, means and the fit; residuals over distance."""
    import numpy as np

    from .. import style
    from ..models.ranging import path_loss_db

    ok = np.isfinite(s.values[rssi_column])
    d = s.distance_m[ok]
    y = s.values[rssi_column][ok]
    pred = fit.p0_dbm - path_loss_db(d, n_p=fit.n_p, d0_m=fit.d0_m, log_base=fit.log_base)
    fig, ax = style.subplots(1, 2, figsize=(10, 3.8))
    ax[0].scatter(d, y, s=4, color=style.COLORS[6], label="samples")
    pd_ = np.array([r["distance_m"] for r in fit.per_distance])
    ax[0].plot(pd_, [r["mean_rssi_dbm"] for r in fit.per_distance], label="mean per "
               "distance", **style.series(0))
    ax[0].plot(pd_, [r["model_rssi_dbm"] for r in fit.per_distance],
               label=f"fit n_p={fit.n_p:.2f}", **style.series(1))
    ax[0].set_xscale("log")
    ax[0].set_xlabel("true distance (m)")
    ax[0].set_ylabel("RSSI (dBm)")
    ax[0].legend()
    ax[1].scatter(d, y - pred, s=4, color=style.COLORS[2])
    ax[1].axhline(0, color="k", lw=0.8)
    ax[1].set_xscale("log")
    ax[1].set_xlabel("true distance (m)")
    ax[1].set_ylabel("residual (dB)")
    style.save(fig, out, "residuals")
