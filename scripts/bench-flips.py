#!/usr/bin/env python3
"""Flip choices in an `agile bench` run: per row, success, failure classes, the flips made,
success on low-friction parts, wrist torque over the flips' turns, and paired outcomes against a
baseline row (same part, same episode seed).

Example:
    scripts/bench-flips.py out/bench-real-choose-20261225/episodes.csv --baseline agile
"""
import argparse
import csv
import statistics
import sys
from collections import Counter, defaultdict


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", help="episodes.csv of an agile bench run")
    ap.add_argument("--baseline", default="agile", help="row the others are paired against")
    ap.add_argument(
        "--low-friction",
        type=float,
        default=None,
        help="also count parts listed with friction_table below this (needs --parts-dir)",
    )
    ap.add_argument("--parts-dir", default=None, help="folder of the part files (for friction)")
    a = ap.parse_args()
    try:
        rows = list(csv.DictReader(open(a.csv, newline="")))
    except OSError as e:
        sys.exit(f"cannot read {a.csv}: {e}")
    friction = {}
    if a.parts_dir:
        import glob
        import os
        import tomllib

        for p in glob.glob(os.path.join(a.parts_dir, "*.toml")):
            with open(p, "rb") as f:
                d = tomllib.load(f)
            friction[d["name"]] = d["friction_table"]

    def low(r):
        if "low_friction" in r["hard_reasons"].split(";"):
            return True
        return a.low_friction is not None and friction.get(r["part"], 1.0) < a.low_friction

    by_row = defaultdict(list)
    for r in rows:
        by_row[r["row"]].append(r)
    for name, rs in by_row.items():
        ok = sum(r["outcome"] == "success" for r in rs)
        back = [r for r in rs if r["face"] == "back"]
        lo = [r for r in rs if low(r)]
        print(f"## {name}: {ok}/{len(rs)} success ({100 * ok / len(rs):.1f} %)")
        print(f"   back-up starts {sum(r['outcome'] == 'success' for r in back)}/{len(back)}")
        print(f"   low-friction parts {sum(r['outcome'] == 'success' for r in lo)}/{len(lo)}")
        print("   failures:", dict(Counter(r["outcome"] for r in rs if r["outcome"] != "success")))
        flips = Counter(f for r in rs for f in r["flips"].split("+") if f)
        print("   flips made:", dict(flips))
        torque = defaultdict(list)
        for r in rs:
            kinds = {f for f in r["flips"].split("+") if f}
            t = float(r["flip_wrist_torque_nm"])
            if len(kinds) == 1 and t == t:
                torque[kinds.pop()].append(t)
        for k, ts in sorted(torque.items()):
            print(f"   flip-turn wrist torque, {k} only: median {median(ts):.3f}, max {max(ts):.3f} N·m (n={len(ts)})")
    base = {(r["part"], r["episode_seed"]): r for r in by_row.get(a.baseline, [])}
    for name, rs in by_row.items():
        if name == a.baseline or not base:
            continue
        won = lost = 0
        for r in rs:
            b = base.get((r["part"], r["episode_seed"]))
            if b is None:
                continue
            s, t = r["outcome"] == "success", b["outcome"] == "success"
            won += s and not t
            lost += t and not s
        print(f"## {name} vs {a.baseline}, paired: {won} succeed only here, {lost} only there")


if __name__ == "__main__":
    main()
