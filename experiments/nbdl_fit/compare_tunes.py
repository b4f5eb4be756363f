"""Issue 10: tunes of the paper's (or the physiological) controller side by side, from their
files only: the tune's ``comparison.json`` and ``mjx-rider validate``'s ``validation.json``.
One Markdown table row per tune, printed:

    python experiments/nbdl_fit/compare_tunes.py NAME=TUNE_DIR:VALIDATE_DIR [...]

TUNE_DIR holds a ``mjx-rider tune`` output (``comparison.json``), VALIDATE_DIR a ``mjx-rider
validate --params TUNE_DIR/result.json`` output. Columns: how the scenarios' ratios to ZN were
combined, the scenarios in which the tuned gains beat ZN on the tuning objective (of all), the
sled's objective (ours / ZN), validate's circle roll and 0.4 g braking pitch (deg), the worst
activation swing about its line in a steady phase or at rest (and where), the largest group
activation held at rest, and validate's passed / rated rows."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _row(doc: dict, case: str, quantity: str, params: str = "default") -> dict | None:
    for r in doc["rows"]:
        if r["case"] == case and r["quantity"].startswith(quantity) and r["params"] == params:
            return r
    return None


def _value(doc: dict, case: str, quantity: str) -> str:
    r = _row(doc, case, quantity)
    return "-" if r is None else f"{float(r['value']):.2f}"


def _worst_swing(doc: dict) -> str:
    rows = [r for r in doc["rows"] if r["case"].startswith("smoothness:")
            and r["params"] == "default" and "oscillation" in r["quantity"]]
    if not rows:
        return "-"
    w = max(rows, key=lambda r: float(r["value"]))
    where = w["quantity"].split("worst: ", 1)[-1]
    return f"{float(w['value']):.3f} ({w['case'].split(': ', 1)[1]}, {where})"


def row(name: str, tune: Path, validate: Path) -> str:
    comp = json.loads((tune / "comparison.json").read_text())
    doc = json.loads((validate / "validation.json").read_text())
    sc = comp["scenarios"]
    wins = [n for n, v in sc.items() if v["ours"]["objective"] < v["zn"]["objective"]]
    sled = sc.get("sled")
    sled_txt = "-" if sled is None else \
        f"{sled['ours']['objective']:.1f} / {sled['zn']['objective']:.1f}"
    # "worst": true was the first form of --zn-relative worst (--zn-worst, 2026-12-25)
    combine = comp.get("combine") or ("worst" if comp.get("worst") else "mean")
    combine = combine if comp.get("scenario_weights") else "equal"
    rest = _row(doc, "at rest (sled lead-in)", "activation held")
    rated = [r for r in doc["rows"] if r["passed"] is not None]
    cells = [name, combine, f"{len(wins)} / {len(sc)}", sled_txt,
             _value(doc, "circle 0.8 g", "max roll"), _value(doc, "braking 0.4 g", "max abs"),
             _worst_swing(doc), "-" if rest is None else f"{float(rest['value']):.3f}",
             f"{sum(bool(r['passed']) for r in rated)} / {len(rated)}"]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| tune | ratios to ZN | beats ZN in | sled objective ours / ZN | circle roll (deg) | "
          "braking 0.4 g pitch (deg) | worst swing about its line (p-p) | rest activation | "
          "validate |\n|---|---|---|---|---|---|---|---|---|")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tunes", nargs="+", metavar="NAME=TUNE_DIR:VALIDATE_DIR")
    a = ap.parse_args(argv)
    lines = [HEADER]
    for item in a.tunes:
        name, sep, dirs = item.partition("=")
        tune, sep2, val = dirs.partition(":")
        if not (sep and sep2 and name):
            sys.exit(f"compare_tunes.py: {item!r} is not NAME=TUNE_DIR:VALIDATE_DIR")
        for d, f in ((Path(tune), "comparison.json"), (Path(val), "validation.json")):
            if not (d / f).is_file():
                sys.exit(f"compare_tunes.py: {d / f}: no such file")
        lines.append(row(name, Path(tune), Path(val)))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
