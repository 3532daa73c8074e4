"""The campaign's table: one row per run, in the file's order, columns in a fixed order,
written as results.parquet and results.csv in the campaign's output directory."""
from __future__ import annotations

from pathlib import Path

from wire.campaign.worker import MAX_LEGS

LEAD = ["index", "key", "mission", "room", "seed"]
OUTCOME = ["until_s", "outcome", "reason", "error", "exit_code", "virtual_s", "wall_s", "rtf",
           "collisions", "distance_m", "sonar_packets_accepted", "sonar_packets_rejected",
           "protocol_events"]
MAP = ["map_nodes", "map_types_ok", "map_correct", "map_mean_abs_err_pct", "map_max_abs_err_pct",
       *(f"map_err_leg{i + 1}_in" for i in range(MAX_LEGS))]
TARGET = ["time_to_target_s", "reached", "final_error_m", "path_m", "smoothness_deg", "stopped_by"]
TAIL = ["faults_fired", "faults_count", "faults_never_fired", "digest_events", "digest_bus",
        "digest_serial", "digest_wires", "run_dir"]


def columns(rows: list[dict], axis_names: list[str]) -> list[str]:
    axes = [a for a in axis_names if a.lower() not in LEAD]
    order = [*LEAD, *axes, *OUTCOME, *MAP, *TARGET, *TAIL]
    present = {k for r in rows for k in r}
    cols = [c for c in order if c in present or c in LEAD or c in axes]
    extra = sorted(present - set(cols))
    return cols + extra


def frame(rows: list[dict], axis_names: list[str]):
    import pandas as pd
    cols = columns(rows, axis_names)
    df = pd.DataFrame([{c: r.get(c) for c in cols} for r in rows], columns=cols)
    for c in df.columns:              # one type per column for Parquet: numbers stay numbers
        if df[c].dtype == object:
            vals = [v for v in df[c] if v is not None]
            if vals and all(isinstance(v, bool) for v in vals):
                df[c] = df[c].astype("boolean")
            elif vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                df[c] = pd.to_numeric(df[c])
            elif vals:
                df[c] = df[c].map(lambda v: None if v is None else str(v)).astype("string")
    return df


def write(rows: list[dict], axis_names: list[str], out: Path):
    df = frame(rows, axis_names)
    df.to_parquet(out / "results.parquet", index=False)
    df.to_csv(out / "results.csv", index=False)
    return df
