"""CLA against COA (thesis 5.3.4) on the fuzzy mission, seed by seed (issue 6 acceptance).

`python -m wire.fuzzy_compare` runs MISSION=fuzzy in ROOM=obstacles (`--room obstacles-tight`:
the old, narrower layout) for seeds 1..10 with each defuzzifier, prints one table and writes the
rows and the per-method totals as JSON (default /tmp/fuzzy_compare/compare.json). It is a thin
wrapper over the campaign machinery (wire.campaign): the same question as a campaign file is
`wire/campaigns/fuzzy-cla-coa.toml`. The runs are a campaign of one-process runs on a Dask
LocalCluster of `--workers` workers, in <out> (results.parquet, report/), each run's files in
<out>/runs/<key>/sim/, linked as <out>/<method>_<rules>_<seed>/; run again, it reuses its rows. E.g. `python -m wire.fuzzy_compare --methods CLA --room
obstacles-tight --until 150 --out /tmp/fz`.

A run counts as reaching the target when the navigator reported success, the world recorded no
collision and the robot really ended within `--tolerance` of the target (the navigator stops
by odometry, which a collision can throw off). Per run: collisions, path length (m, the world
trajectory sampled every 0.1 s), smoothness (sum of absolute heading changes between samples,
deg), virtual time, and what stopped it: "echo-wait-stalled" (the sonar board hung, as its
firmware does when a module never hears an echo) or "sonar-stale" (the navigator stood still
for want of packets).

`--rules consistent` runs 5.3.5's table with each term to its same-centred direction instead of
the default as printed (passed to the navigator as the run's `fuzzy_rules` option). `--set
key=value` (repeatable) passes further navigator options the same way, e.g. `--set detour=off`
runs the thesis's plain CLA, `--set keep_off_in=0` drops the keep-off bias.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from wire.campaign.worker import path_metrics  # noqa: F401  (this module's API since issue 6)

SEEDS = tuple(range(1, 11))
METHODS = ("CLA", "COA")
TOLERANCE_M = 0.25
COLUMNS = ("method", "rules", "seed", "reached", "outcome", "collisions", "final_error_m",
           "path_m", "smoothness_deg", "time_s", "stopped_by")


def campaign_doc(seeds, methods, rules, room, target, until_s, options) -> dict:
    """The comparison as a campaign document (what wire/campaigns/fuzzy-cla-coa.toml holds)."""
    from world.room import load_room
    goal = tuple(target) if target else load_room(room).target
    doc = {"name": "fuzzy-compare", "runner": "inprocess",
           "vars": {"MISSION": "fuzzy", "ROOM": room, "TARGET": ",".join(repr(float(v)) for v in goal)},
           "axes": {"DEFUZZ": list(methods), "SEED": list(seeds)},
           "params": {**(options or {}), "fuzzy_rules": list(rules)}}
    if until_s is not None:
        doc["limits"] = {"fuzzy": float(until_s)}
    return doc


def _row(r: dict, goal, tolerance: float) -> dict:
    """A campaign row -> this module's row (COLUMNS and the target)."""
    reached = bool(r["outcome"] == "success" and r.get("collisions") == 0
                   and r.get("final_error_m") is not None and r["final_error_m"] <= tolerance)
    return {"method": r["DEFUZZ"], "rules": r["param.fuzzy_rules"], "seed": r["seed"], "reached": reached,
            "outcome": r["outcome"], "collisions": r.get("collisions"),
            "final_error_m": r.get("final_error_m"), "path_m": r.get("path_m"),
            "smoothness_deg": r.get("smoothness_deg"), "time_s": round(r.get("virtual_s") or 0.0, 1),
            "stopped_by": r.get("stopped_by", "-"), "target": list(goal)}


def compare(seeds=SEEDS, methods=METHODS, rules=("as-printed",), room="obstacles", target=None,
            until_s=None, out_root=None, workers=2, tolerance=TOLERANCE_M, options=None):
    """All runs (seeds x methods x rules) -> rows, ordered by rules, method, seed.

    `options`: further navigator params for every run (RunConfig.extra)."""
    import tempfile
    from wire.campaign import engine
    from wire.campaign.spec import build
    doc = campaign_doc(seeds, methods, rules, room, target, until_s, options)
    goal = [float(v) for v in doc["vars"]["TARGET"].split(",")]
    with tempfile.TemporaryDirectory(prefix="fuzzy-compare-") as tmp:
        out = Path(out_root) if out_root else Path(tmp)
        campaign = build(doc, out / "fuzzy-compare.toml", str(out))
        rows = engine.run(campaign, workers=max(1, workers), progress_stream=open(os.devnull, "w"))
        for r in rows:                 # the per-run directories under their old names
            link = out / f"{r['DEFUZZ']}_{r['param.fuzzy_rules']}_{r['seed']}"
            if link.is_symlink():
                link.unlink()
            if not link.exists():
                link.symlink_to(Path(r["run_dir"]) / "sim")
    order = {(r, m, s): i for i, (r, m, s) in enumerate((r, m, s) for r in rules for m in methods for s in seeds)}
    out_rows = [_row(r, goal, tolerance) for r in rows]
    return sorted(out_rows, key=lambda r: order[(r["rules"], r["method"], r["seed"])])


def run_row(method, seed, rules="as-printed", room="obstacles", target=None, until_s=None,
            out_root=None, tolerance=TOLERANCE_M, options=None):
    """One mission run -> one table row (a dict with COLUMNS)."""
    return compare((seed,), (method,), (rules,), room, target, until_s, out_root, 1, tolerance, options)[0]


def totals(rows):
    """Per (method, rules): runs, reached, collisions, mean path and smoothness of all runs."""
    out = {}
    for r in rows:
        key = f"{r['method']}/{r['rules']}"
        t = out.setdefault(key, {"runs": 0, "reached": 0, "collisions": 0, "path_m": 0.0,
                                 "smoothness_deg": 0.0})
        t["runs"] += 1
        t["reached"] += int(r["reached"])
        t["collisions"] += r["collisions"]
        t["path_m"] += r["path_m"]
        t["smoothness_deg"] += r["smoothness_deg"]
    for t in out.values():
        t["mean_path_m"] = round(t.pop("path_m") / t["runs"], 3)
        t["mean_smoothness_deg"] = round(t.pop("smoothness_deg") / t["runs"], 1)
    return out


def table(rows):
    """The rows as aligned text, one per run, then the totals."""
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in COLUMNS}
    lines = ["  ".join(c.ljust(widths[c]) for c in COLUMNS)]
    lines += ["  ".join(str(r[c]).ljust(widths[c]) for c in COLUMNS) for r in rows]
    for key, t in totals(rows).items():
        lines.append(f"{key}: reached {t['reached']}/{t['runs']}, collisions {t['collisions']}, "
                     f"mean path {t['mean_path_m']} m, mean smoothness {t['mean_smoothness_deg']} deg")
    return "\n".join(lines)


def parse_options(pairs):
    """["key=value", ...] -> {key: float or str}."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set {pair!r}: expected KEY=VALUE")
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = value
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-10", help="e.g. 1-10 or 1,2,5")
    ap.add_argument("--methods", default="CLA,COA")
    ap.add_argument("--rules", default="as-printed", help="as-printed, consistent or both, comma-separated")
    ap.add_argument("--room", default="obstacles")
    ap.add_argument("--target", default=None, help="x,y in metres (default: the room's [target])")
    ap.add_argument("--until", type=float, default=None, help="virtual seconds (default: the mission's 300)")
    ap.add_argument("--out", default="/tmp/fuzzy_compare")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tolerance", type=float, default=TOLERANCE_M)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a navigator option for every run, e.g. detour=off")
    a = ap.parse_args(argv)
    if "-" in a.seeds:
        lo, hi = (int(v) for v in a.seeds.split("-"))
        seeds = tuple(range(lo, hi + 1))
    else:
        seeds = tuple(int(v) for v in a.seeds.split(","))
    target = tuple(float(v) for v in a.target.split(",")) if a.target else None
    rows = compare(seeds, tuple(a.methods.split(",")), tuple(a.rules.split(",")), a.room, target,
                   a.until, a.out, a.workers, a.tolerance, parse_options(a.set))
    print(table(rows))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.json").write_text(json.dumps({"rows": rows, "totals": totals(rows)}, indent=1))
    print(f"wrote {out / 'compare.json'}")


if __name__ == "__main__":
    main()
