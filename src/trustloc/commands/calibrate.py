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

    args.input = str(resolve_input(args.input, args.data))   # relative: also the data folder

    import numpy as np

    from ..config import to_toml
    from ..errors import ConfigError, InputError
    from ..io.outputs import output_folder
    from ..io.readers import read_hanyang_static
    from ..real.calibrate import fit_path_loss
    from ..real.outputs import write_json

    cols = [args.rssi_column] + ([args.range_column] if args.range_column else [])
    s = read_hanyang_static(args.input, columns=tuple(cols))
    fit = fit_path_loss(s.distance_m, s.values[args.rssi_column], log_base=args.log_base,
                        confidence=args.confidence)
    try:   # the model is checked before anything is written
        model = fit.ranging_model()
    except ConfigError as exc:
        raise InputError(f"{args.input}: the fit gives no valid path-loss model ({exc})") \
            from None
    data = fit.to_dict()
    data["input"] = str(args.input)
    data["reader"] = dict(s.report)
    if args.range_column:
        rng = s.values[args.range_column]
        ok = np.isfinite(rng)
        err = rng[ok] - s.distance_m[ok]
        data["range_error_m"] = {"mean": float(err.mean()) if err.size else None,
                                 "std": float(err.std(ddof=1)) if err.size > 1 else None,
                                 "n": int(ok.sum())}
    head = (f"# RangingModel fitted by 'trustloc calibrate' to {fit.n_samples} RSSI samples of "
            f"{args.input}\n# (OLS, log base {fit.log_base}; sigma_r fixed at the residual "
            "std: min = max).\n# Under [scenario.ranging] so that 'trustloc simulate --config "
            "SCENARIO.toml --config ranging.toml'\n# uses it; 'trustloc localize --ranging "
            "ranging.toml' reads it too.\n\n[scenario.ranging]\n")
    final = Path(args.out)
    # all or nothing: a temporary folder beside --out, moved into place on success
    with output_folder(final) as o:
        out = o.dir
        write_json(o / "fit.json", data)
        (o / "ranging.toml").write_text(head + to_toml(model))
        if not args.no_plot:
            _plot(fit, s, args.rssi_column, out)
    if not args.quiet:
        c = int(round(100 * fit.confidence))
        print(f"P_r(d0) = {fit.p0_dbm:.2f} dBm [{fit.p0_ci[0]:.2f}, {fit.p0_ci[1]:.2f}], "
              f"n_p = {fit.n_p:.3f} [{fit.n_p_ci[0]:.3f}, {fit.n_p_ci[1]:.3f}], "
              f"σ_r = {fit.sigma_db:.2f} dB [{fit.sigma_ci[0]:.2f}, {fit.sigma_ci[1]:.2f}] "
              f"({c} % intervals, log{fit.log_base}, {fit.n_samples} samples, "
              f"{fit.n_skipped} skipped) -> {final}")
        from ..io.log import drops_summary

        if drops_summary(s.report):
            print(f"  reader: {s.report['rows']} rows in {len(s.report['files'])} files; "
                  f"{drops_summary(s.report)}")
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
