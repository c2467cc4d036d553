#!/usr/bin/env python3
"""Writes the cross-protocol tables of MODEL_CARD.md and README.md from one results.json.

    .venv/bin/python scripts/card_tables.py out/cross-protocol/results.json [--tag bundled]

`scripts/cross-protocol` writes results.json; this fills the `<!-- gen:NAME -->` blocks
card-table and bar (MODEL_CARD.md) and zoo-table and zoosummary (README.md) so that the two
documents quote the same run, digit for digit. A run with `--camera` adds the delivered output
with each view's camera known (`complete --camera`) as a column and a line of the bar. The previous default's row is a constant: it was
measured once (session 1) on the same set with the same command and that model is retired.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GROUPS = {"overall": "overall", "compact": "compact household", "thin": "thin tools",
          "flat": "flat objects", "furniture": "furniture-sized"}
# gascn-small-default, delivered, CD-L1/diag ×1e3 and F@1 % diag (MODEL_CARD.md says where from).
PREVIOUS = {"overall": (36.37, 0.231), "compact": (33.56, 0.234), "thin": (31.42, 0.310),
            "flat": (37.66, 0.205), "furniture": (44.75, 0.193)}


def pair(row: dict) -> str:
    return f"{1e3 * row['cd_l1_diag']:.2f} / {row['f_diag']:.3f}"


def fill(text: str, name: str, body: str, path: Path) -> str:
    pat = re.compile(rf"(<!-- gen:{name} -->)(.*?)(<!-- /gen:{name} -->)", re.S)
    if not pat.search(text):
        raise SystemExit(f"card_tables: {path} has no <!-- gen:{name} --> block")
    return pat.sub(lambda m: m.group(1) + body + m.group(3), text, count=1)


def write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--tag", default="bundled", help="the model's tag in results.json (default: bundled)")
    a = ap.parse_args(argv)
    blob = json.loads(a.results.read_text())
    agg, raw, dl, cam = blob["aggregate"], f"raw {a.tag}", f"delivered {a.tag}", f"camera {a.tag}"
    if dl not in blob["rows"]:
        raise SystemExit(f"card_tables: {a.results} has no row {dl!r} (rows: {blob['rows']})")
    with_camera = cam in blob["rows"]

    card, zoo, ratios, met_cd, met_f, cam_cd, cam_f = [], [], {}, [], [], [], []
    for g, label in GROUPS.items():
        r = agg[g]["rows"]
        p, w, d = r["partial"], r[raw], r[dl]
        ratio, gain = d["cd_l1_diag"] / p["cd_l1_diag"], d["f_diag"] - p["f_diag"]
        ratios[g] = (ratio, gain)
        if ratio <= 0.5:
            met_cd.append(label)
        if gain >= 0.10:
            met_f.append(label)
        camera = ""
        if with_camera:
            c = r[cam]
            c_ratio, c_gain = c["cd_l1_diag"] / p["cd_l1_diag"], c["f_diag"] - p["f_diag"]
            if c_ratio <= 0.5:
                cam_cd.append(label)
            if c_gain >= 0.10:
                cam_f.append(label)
            camera = f" {pair(c)} | {c_ratio:.2f} / {c_gain:+.3f} |"
        prev = f"{PREVIOUS[g][0]:.2f} / {PREVIOUS[g][1]:.3f}"
        card.append(f"| {label} | {agg[g]['views']} | {pair(p)} | {prev} | {pair(w)} | **{pair(d)}** | "
                    f"{ratio:.2f} / {gain:+.3f} | {1e3 * p['cd_l1']:.2f} / {p['f_1cm']:.3f} → "
                    f"{1e3 * d['cd_l1']:.2f} / {d['f_1cm']:.3f} | {100 * d['outliers']:.2f} % |{camera}")
        zoo.append(f"| {label} | {agg[g]['views']} | {pair(p)} | {pair(w)} | **{pair(d)}** | "
                   f"{ratio:.2f} / {gain:+.3f} | {prev} |{camera}")

    def by(part: str) -> str:
        return "; ".join(f"{k} {pair(v['rows'][dl])} (partial {pair(v['rows']['partial'])})"
                         for k, v in agg[part].items())

    s = blob["set"]
    cam_head = " camera known (`--camera`) | its ÷ / − partial |" if with_camera else ""
    cam_rule = "---:|---:|" if with_camera else ""
    card_body = "\n".join([
        "",
        "| group | views | partial | previous default, delivered | raw | delivered | delivered ÷ partial (CD) / "
        "− partial (F) | mm / F@1 cm: partial → delivered | delivered points > 15 % diag |" + cam_head,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|" + cam_rule,
        *card, "",
        f"By protocol, delivered: {by('protocols')}.", "",
        f"By source, delivered: {by('sources')}.", "",
        f"Set `{s['fingerprint']}`, {blob['seconds']:.0f} s on 2 cores for the whole run (`scripts/cross-protocol`).",
        ""])
    zoo_body = "\n".join(["",
                          "| group | views | partial | `gascn-cpu-default` raw | **delivered** | delivered ÷ partial "
                          "(CD) / − partial (F) | previous default (`small`), delivered |" + cam_head,
                          "|---|---:|---:|---:|---:|---:|---:|" + cam_rule, *zoo, ""])

    def listing(xs: list[str]) -> str:
        return ", ".join(xs) if xs else "none"
    bar = f"Met: the CD half for {listing(met_cd)}; the F half for {listing(met_f)}."
    if with_camera:
        bar += (f" With the camera known (`complete --camera`): the CD half for {listing(cam_cd)}; "
                f"the F half for {listing(cam_f)}.")
    groups = [g for g in GROUPS if g != "overall"]
    best = min(groups, key=lambda g: ratios[g][0])
    worst = max(groups, key=lambda g: ratios[g][0])
    o, op = agg["overall"]["rows"][dl], agg["overall"]["rows"]["partial"]
    summary = (f"Overall the delivered output has {ratios['overall'][0]:.2f} × the partial's CD/diag and adds "
               f"F {ratios['overall'][1]:+.3f} at 1 % of the diagonal; {GROUPS[best]} objects do best "
               f"({ratios[best][0]:.2f} ×, {ratios[best][1]:+.3f}), {GROUPS[worst]} least "
               f"({ratios[worst][0]:.2f} ×, {ratios[worst][1]:+.3f}). In metres: {1e3 * o['cd_l1']:.1f} mm CD-L1 "
               f"and F@1 cm {o['f_1cm']:.2f} against the partial's {1e3 * op['cd_l1']:.1f} mm and "
               f"{op['f_1cm']:.2f}.")

    mc, rd = ROOT / "MODEL_CARD.md", ROOT / "README.md"
    t = fill(fill(mc.read_text(), "card-table", card_body, mc), "bar", bar, mc)
    u = fill(fill(rd.read_text(), "zoo-table", zoo_body, rd), "zoosummary", summary, rd)
    write(mc, t)
    write(rd, u)
    print(bar)
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
