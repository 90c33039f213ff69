"""Record a full run in the repository and refresh every generated part of the docs from it.

One command::

    python benchmarks/refresh_docs.py --from RUN_DIR [--reading NAME=DIR ...] [--figures]
                                      [--screenshots]

* ``--from RUN_DIR`` (a folder written by ``trustloc reproduce --workers 2 --seed 0``):
  copies each experiment's ``summary.json`` and ``claims.json`` (re-judged by this version
  on the run's ``results.csv`` where it is there) into ``docs/repro/full-run/<id>/`` (the
  recorded run), with the per-step curves of
  ``reputation-propagation`` (``curves.json``, from its ``results.csv``), and writes
  ``docs/repro/full-run/README.md`` (the run's command, seed and versions);
* every generated block of ``README.md`` and ``docs/`` is then recomputed from the recorded
  run and the records of ``benchmarks/records/`` (:mod:`trustloc.report.docblocks`), and the
  readings study's pages from its record (``benchmarks/readings_study.py``, ``RECORD``);
  without ``--from`` only this step runs;
* ``--figures`` copies the run's figures over those of ``docs/figures`` (same names);
* ``--screenshots`` rebuilds ``RUN_DIR/report.html`` and the README's screenshots
  (``docs/img/screenshots.py``: headless chromium + selenium, where installed).

``tests/test_docblocks.py`` fails when a block differs from what the recorded run gives.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))     # the readings study's modules

from trustloc.report import docblocks  # noqa: E402

#: (experiment, share, noise) of the recorded per-step curves
CURVES = {"reputation-propagation": {"malicious_share": 0.3, "noise": "paper"}}


def curves(run_dir: Path, exp_id: str, where: dict) -> dict:
    """``{config: [mean error per step]}`` of the ``kind = "curve"`` rows of a run."""
    from trustloc.runner.sweep import load_results

    rows, _ = load_results(run_dir / exp_id)
    acc: dict = {}
    for r in rows:
        if r.get("kind") != "curve" or any(r.get(k) != v for k, v in where.items()):
            continue
        c = acc.setdefault(r["config"], {}).setdefault(int(r["step"]), [0.0, 0])
        c[0] += r["error_m"] * r["runs"]
        c[1] += r["runs"]
    return {k: [round(d[t][0] / d[t][1], 6) for t in sorted(d)] for k, d in acc.items()
            if ":" not in k}


def record(run_dir: Path, dest: Path | None = None) -> list[str]:
    """Copy a run folder's summaries and claims (and curves) into ``dest``."""
    top = dest is None
    dest = ROOT / docblocks.RECORDED if dest is None else dest
    ids = sorted(p.parent.name for p in run_dir.glob("*/summary.json"))
    missing = [i for i in ids if not (run_dir / i / "claims.json").is_file()]
    if missing:
        raise SystemExit(f"{run_dir}: no claims.json for {missing}; rerun them with this "
                         f"version (trustloc run ID) first")
    from trustloc.runner.sweep import claims_json, load_results

    for i in ids:
        (dest / i).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_dir / i / "summary.json", dest / i / "summary.json")
        if (run_dir / i / "results.csv").is_file():
            # the claims re-judged by this version on the run's own rows (the same as the
            # run's claims.json unless a claim's code changed since)
            rows, summary = load_results(run_dir / i)
            (dest / i / "claims.json").write_text(claims_json(i, summary, rows))
        else:
            shutil.copyfile(run_dir / i / "claims.json", dest / i / "claims.json")
        if i in CURVES and (run_dir / i / "results.csv").is_file():
            (dest / i / "curves.json").write_text(
                json.dumps(curves(run_dir, i, CURVES[i]), indent=1) + "\n")
    if not top:
        return ids
    metas = {i: json.loads((dest / i / "summary.json").read_text()).get("_meta", {})
             for i in ids}
    versions = sorted({m.get("trustloc_version", "?") for m in metas.values()})
    seeds = sorted({str(m.get("seed")) for m in metas.values()})
    quick = sorted({str(m.get("quick")) for m in metas.values()})
    (dest / "README.md").write_text(
        "# The recorded full run (generated)\n\n"
        "Every number of the docs' generated blocks comes from these files: each "
        "experiment's `summary.json` and `claims.json` of one full reproduction "
        "(`trustloc reproduce --workers 2 --seed 0`), recorded by "
        "`python benchmarks/refresh_docs.py --from RUN_DIR`.\n\n"
        f"- experiments: {', '.join(ids)}\n- seeds: {', '.join(seeds)}\n"
        f"- quick: {', '.join(quick)}\n- trustloc versions: {', '.join(versions)}\n\n"
        "`readings/<name>/<id>/`: the same experiment run under one alternative reading "
        "(`--reading NAME=DIR`), e.g. `readings/attack-start-1/reputation-propagation` from "
        "`trustloc run reputation-propagation --set stalking.base.attack_start_step=1 "
        "--workers 2 --seed 0`.\n")
    return ids


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="run_dir", help="a full run's folder to record first")
    ap.add_argument("--reading", action="append", default=[], metavar="NAME=DIR",
                    help="also record a run under a reading (docs/repro/full-run/readings/NAME)")
    ap.add_argument("--figures", action="store_true", help="copy its figures to docs/figures")
    ap.add_argument("--screenshots", action="store_true",
                    help="rebuild its report.html and the README's screenshots")
    args = ap.parse_args(argv)
    run_dir = Path(args.run_dir) if args.run_dir else None
    if run_dir is not None:
        ids = record(run_dir)
        print(f"recorded {len(ids)} experiments from {run_dir} in {docblocks.RECORDED}")
        for spec in args.reading:
            name, _, folder = spec.partition("=")
            got = record(Path(folder), ROOT / docblocks.RECORDED / "readings" / name)
            print(f"recorded reading {name}: {', '.join(got)}")
        if args.figures:
            for png in sorted((ROOT / "docs" / "figures").glob("*.png")):
                found = list(run_dir.glob(f"*/{png.name}"))
                if found:
                    shutil.copyfile(found[0], png)
                    print(f"figure {png.name} <- {found[0]}")
        if args.screenshots:
            from trustloc.report import write_report

            write_report(run_dir)
            subprocess.run([sys.executable, str(ROOT / "docs" / "img" / "screenshots.py"),
                            str(run_dir)], check=False)
    changed = docblocks.refresh(ROOT)
    changed += readings_pages()
    print("refreshed: " + (", ".join(changed) if changed else "nothing (all blocks current)"))
    return 0


def readings_pages() -> list[str]:
    """Rewrite the readings study's pages (``docs/repro/readings.md`` and the readings blocks
    of ``docs/reproduction.md``) from its record, without running anything (the study itself:
    ``benchmarks/readings_study.py``)."""
    import readings_report
    import readings_study

    record = readings_study.RECORD
    if not record.is_file():
        return []
    data = json.loads(record.read_text(encoding="utf-8"))
    pages = readings_report.write_docs(data["full"], readings_study.readings(), write=False,
                                       source=record.relative_to(ROOT).as_posix())
    out = []
    for rel, text in pages.items():
        if (ROOT / rel).read_text(encoding="utf-8") != text:
            (ROOT / rel).write_text(text, encoding="utf-8")
            out.append(rel)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
