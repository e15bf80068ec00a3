"""Reads an .rrd recording of active-damping with the real Rerun reader (rerun-sdk 0.36.3)
and checks it: `rerun rrd verify`, the sample count of /base/y_b, and (with a CSV of the same
run) that y_b matches the CSV to 1e-12.

usage: check_rrd.py RRD [--csv CSV] [--rows N] [--min-rows N] [--entities a,b,...] [--text SUBSTRING]
"""

import argparse
import subprocess
import sys

import rerun as rr  # noqa: F401  (imports the SDK the reader needs)
from rerun.experimental import RrdReader


def column(store, entity):
    df = store.reader(index="sim_time", contents=entity).to_pandas()
    name = f"{entity}:Scalars:scalars"
    if name not in df.columns:
        raise SystemExit(f"{entity}: no column {name}; columns are {list(df.columns)}")
    df = df[df[name].notna()]
    t = df["sim_time"].dt.total_seconds().to_numpy()
    y = df[name].map(lambda v: float(v[0])).to_numpy()
    return t, y


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("--csv")
    ap.add_argument("--rows", type=int)
    ap.add_argument("--min-rows", type=int, default=1)
    ap.add_argument("--entities", default="")
    ap.add_argument("--text")
    a = ap.parse_args()

    verify = subprocess.run(["rerun", "rrd", "verify", a.rrd], capture_output=True, text=True)
    if verify.returncode != 0:
        raise SystemExit(f"rerun rrd verify failed:\n{verify.stdout}\n{verify.stderr}")
    print("verify:", (verify.stderr or verify.stdout).strip().splitlines()[-1])

    store = RrdReader(a.rrd).stream().collect()
    t, y = column(store, "/base/y_b")
    print(f"/base/y_b: {len(y)} samples, t from {t.min():.3f} to {t.max():.3f} s")
    if a.rows is not None and len(y) != a.rows:
        raise SystemExit(f"expected {a.rows} samples of /base/y_b, found {len(y)}")
    if len(y) < a.min_rows:
        raise SystemExit(f"expected at least {a.min_rows} samples of /base/y_b, found {len(y)}")

    for e in filter(None, a.entities.split(",")):
        te, _ = column(store, e)
        print(f"{e}: {len(te)} samples")
        if len(te) == 0:
            raise SystemExit(f"{e} is empty")

    if a.text:
        df = store.reader(index="sim_time", contents="/events").to_pandas()
        texts = [str(v) for col in df.columns if col.endswith(":text") for v in df[col].dropna()]
        if not any(a.text in s for s in texts):
            raise SystemExit(f"no event containing {a.text!r}; events: {texts[:10]}")
        print(f"events: {len(texts)} entries, one contains {a.text!r}")

    if a.csv:
        import numpy as np

        data = np.genfromtxt(a.csv, delimiter=",", names=True)
        if len(data) != len(y):
            raise SystemExit(f"CSV has {len(data)} rows, the recording {len(y)}")
        order = np.argsort(t)
        dt = np.max(np.abs(t[order] - data["t"]))
        dy = np.max(np.abs(y[order] - data["y_b"]))
        print(f"vs CSV: max |Δt| = {dt:.3e} s, max |Δy_b| = {dy:.3e} m")
        if dy > 1e-12:
            raise SystemExit(f"y_b differs from the CSV by {dy:e} m (> 1e-12)")
        if dt > 1e-9:
            raise SystemExit(f"sim_time differs from the CSV's t by {dt:e} s")
    print("ok")


if __name__ == "__main__":
    sys.exit(main())
