"""Floor-plan pools (galopp-maps --out DIR): 16 plans of one in a 4 x 4 grid, and each pool's
statistics.

    galopp-maps --set map=rooms --seed 1 --out runs/floor_plans/30x30
    python3 docs/results/floor_plans/draw.py runs/floor_plans/30x30 [more pools] \
        --png floor_plans_16.png --stats pool_stats.csv

Reads each DIR/summary.csv (one row per map: name, file, free_fraction, rooms, ...) and the ASCII
maps it names ('#' wall, '.' floor). Walls are drawn black, floors white.
"""
import argparse
import csv
import os
import statistics
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_rows(folder):
    path = os.path.join(folder, "summary.csv")
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        sys.exit(f"draw.py: cannot read {path}: {e.strerror}")
    if not rows:
        sys.exit(f"draw.py: {path} lists no map")
    return rows


def read_map(folder, row):
    path = os.path.join(folder, row["file"])
    with open(path) as f:
        lines = [line.rstrip("\n") for line in f if line.strip()]
    grid = np.array([[ch == "#" for ch in line] for line in lines], dtype=bool)
    if grid.shape != (int(row["height"]), int(row["width"])):
        sys.exit(f"draw.py: {path} is {grid.shape[0]} x {grid.shape[1]}, summary.csv says "
                 f"{row['height']} x {row['width']}")
    return grid


def atomic_save(fig, path):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def draw(folder, rows, png, first):
    shown = rows[first:first + 16]
    h, w = int(shown[0]["height"]), int(shown[0]["width"])
    fig, axes = plt.subplots(4, 4, figsize=(11, 11 * h / w + 0.8))
    for ax in axes.flat:
        ax.axis("off")
    for ax, row in zip(axes.flat, shown):
        grid = read_map(folder, row)
        ax.imshow(np.where(grid, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        # The grid's edge is the building's outer wall (no cell beyond it can be entered).
        h, w = grid.shape
        ax.add_patch(plt.Rectangle((-0.5, -0.5), w, h, fill=False, edgecolor="black", linewidth=3))
        rooms = f"{row['rooms']} rooms, " if row.get("rooms") else ""
        ax.set_title(f"{row['name']}: {rooms}free {float(row['free_fraction']):.2f}", fontsize=9)
    fig.suptitle(f"{len(shown)} plans of a pool of {len(rows)} ({h} x {w}; black: walls; the frame: the grid's edge)", fontsize=11)
    fig.tight_layout()
    atomic_save(fig, png)
    print(f"wrote {png}")


def stats(pools, path):
    """Min, mean and max of each column of summary.csv over each pool's maps; one CSV."""
    out = [["pool", "maps", "statistic", "min", "mean", "max"]]
    for label, rows in pools:
        for key in ("free_fraction", "rooms", "corridors", "doors"):
            xs = [float(r[key]) for r in rows if r.get(key)]
            if xs:
                out.append([label, len(xs), key, f"{min(xs):g}", f"{statistics.mean(xs):.3f}", f"{max(xs):g}"])
    text = "".join(",".join(map(str, line)) + "\n" for line in out)
    print(text, end="")
    if path:
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(suffix=".csv", dir=folder)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, 0o644)  # mkstemp makes 0600
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        print(f"wrote {path}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("folders", nargs="+", help="galopp-maps --out folders (the pool name: the folder's name)")
    p.add_argument("--png", help="draw 16 plans of the first folder's pool here")
    p.add_argument("--first", type=int, default=0, help="first plan drawn (default 0)")
    p.add_argument("--stats", help="write each pool's min/mean/max here (CSV)")
    a = p.parse_args()
    pools = [(os.path.basename(os.path.normpath(f)), read_rows(f)) for f in a.folders]
    if a.png:
        draw(a.folders[0], pools[0][1], a.png, a.first)
    stats(pools, a.stats)


if __name__ == "__main__":
    main()
