"""Episode renders drawn like the paper's figures (the `galopp render` of issue 16).

    python3 -m galopp.render --run-dir RUN [--policy galopp|galopp-sampled] --out DIR
    python3 -m galopp.render --config configs/two_room.yaml --policy gs --out DIR [--set key=value]
    python3 -m galopp.render --flight-log runs/fly/flight.csv --policy gs --set num_agents=3 \
        --set num_anchors=1 --out DIR     # a flight of galopp-fly, with the flight's config, policy, seed

One episode of a trained policy (RUN/policy.pt with RUN/config.yaml, or --checkpoint and
--config) or of a baseline (rs, rsec, gs), from env seed --seed: episode --episode is the same
episode as the evaluation's episode of that index (`galopp eval`, the trainer's eval.json),
since every env's random stream is addressed by (seed, env index, episode). Each frame:
obstacles black, the ground-truth penalty as staleness -R (steps since a cell was last seen,
capped at Rmax) on a colour map with its colour bar (up to the episode's largest staleness,
or --vmax), anchors as red stars, auxiliaries as
dark-blue triangles (hollow while unlocalized), communication links as red lines, and a
fading trail of each agent's last 30 steps. Written to DIR:

  episode.gif (episode.mp4 with --format mp4 where ffmpeg exists), frame_<t>.png for the
  steps of --frames, trajectory.png/.svg (every agent's path, then each agent's occupancy),
  episode.json (policy, map, steps, return, each agent's share of steps per region).

Each file is written atomically (galopp.files); one that cannot be written ends the command
with one line naming it, exit status 2.

The VecEnv exports no obstacle buffer, so the obstacles are read once from the C++ render
(`VecEnv.render`, whose obstacle cells alone are black). An episode auto-resets on its
last step (SPEC 7), so at most T - 1 steps are drawn.

A flight (--flight-log, the CSV of `galopp-fly --flight-log`: one row per drone per leg) is
drawn the same way with one frame per leg: the drones at the cells they flew to (their
measured positions snapped to cells), over the staleness, localization and links of the
simulator at that leg's grid step. Those come from replaying the flight's simulator (the same
config, policy and --seed as galopp-fly; env 0 of a one-env VecEnv, as the executor runs it),
and the replay must predict every leg's logged cells, else the render refuses: it would be
another episode's map.
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import animation, colors, ticker  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

import galopp  # noqa: E402
from galopp import files  # noqa: E402

BASELINES = ("rs", "rsec", "gs")
ANCHOR_COLOR = (0.86, 0.0, 0.0)        # red stars
AUXILIARY_COLOR = (0.0, 0.0, 0.45)     # dark-blue triangles
LINK_COLOR = (1.0, 0.0, 0.0)           # red lines
ANCHOR_TRAIL = (1.0, 0.55, 0.35)
AUXILIARY_TRAIL = (0.25, 0.45, 0.95)
# Staleness: light yellow (fresh) to green; the darkest 15% of YlGn is left out so that
# stale cells stay apart from the black obstacles and the dark-blue auxiliaries.
STALENESS_CMAP = colors.ListedColormap(plt.get_cmap("YlGn")(np.linspace(0.0, 0.85, 256)),
                                       name="staleness").with_extremes(bad="black")


@dataclass
class Episode:
    policy: str
    map_name: str
    obstacles: np.ndarray   # [H, W] bool
    is_anchor: np.ndarray   # [N] bool
    rmax: float
    episode_length: int     # T
    positions: np.ndarray   # [S + 1, N, 2] int (row, col); index 0 is the state after reset
    localized: np.ndarray   # [S + 1, N] bool
    adjacency: np.ndarray   # [S + 1, N, N] bool
    staleness: np.ndarray   # [S + 1, H, W] float32, -R (0 on obstacles)
    rewards: np.ndarray     # [S + 1] team reward of each step (0 at reset)
    # A flight: frame k is leg k, at this grid step ([S + 1] int); None for a simulated episode.
    grid_steps: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.positions) - 1

    @property
    def episode_return(self) -> float:
        return float(self.rewards.sum())


def obstacles_of(env, e: int) -> np.ndarray:
    """[H, W] bool: a cell is an obstacle where any pixel of its 4 x 4 block in the C++ render
    is black (free cells, agents and links are never black; a 1-pixel link may cross an
    obstacle block, never all 16 pixels of it)."""
    img = env.render(e, 4).numpy().reshape(env.height, 4, env.width, 4, 3)
    return (img.sum(axis=-1) == 0).any(axis=(1, 3))


def load_config(path: str | None, sets: list[str]) -> "galopp.EnvConfig":
    d = galopp.EnvConfig.from_yaml(path).to_dict() if path else galopp.EnvConfig().to_dict()
    for kv in sets:
        k, sep, v = kv.partition("=")
        if not sep:
            raise SystemExit(f"render: --set '{kv}': expected key=value")
        d[k] = v
    return galopp.EnvConfig.from_dict(d)


def record_episode(cfg, policy, steps: int | None = None, seed: int = 0, episode: int = 0,
                   sampled: bool = False, name: str | None = None) -> Episode:
    """Steps env `episode` of VecEnv(cfg, episode + 1, seed) for `steps` steps (default
    T - 1) under a baseline name or a galopp.Policy and records what the frames draw."""
    T = int(cfg.to_dict()["episode_length"])
    steps = T - 1 if steps is None else steps
    if not 0 <= steps <= T - 1:
        raise SystemExit(f"render: steps = {steps}: expected 0..{T - 1} (the episode resets at T = {T})")
    env = galopp.VecEnv(cfg, episode + 1, "cpu", seed, 1)
    e = episode
    buf = {k: env.buffer(k) for k in ("position", "localized", "adjacency", "penalty", "reward", "is_anchor")}

    def snap():
        return (buf["position"][e].numpy().copy(), buf["localized"][e].numpy().astype(bool),
                buf["adjacency"][e].numpy().astype(bool), -buf["penalty"][e].numpy(), float(buf["reward"][e]))

    frames = [snap()[:4] + (0.0,)]
    for _ in range(steps):
        if isinstance(policy, str):
            env.baseline_actions(policy)
        else:
            policy.act(env, sampled)
        env.step_inplace()
        frames.append(snap())
    env.check_errors()
    pos, loc, adj, stale, rew = (np.stack([f[i] for f in frames]) for i in range(5))
    if name is None:
        name = policy if isinstance(policy, str) else ("galopp-sampled" if sampled else "galopp")
    return Episode(policy=name, map_name=cfg.to_dict()["map"], obstacles=obstacles_of(env, e),
                   is_anchor=buf["is_anchor"][e].numpy().astype(bool), rmax=float(cfg.to_dict()["rmax"]),
                   episode_length=T, positions=pos, localized=loc, adjacency=adj,
                   staleness=stale.astype(np.float32), rewards=rew.astype(np.float64))


@dataclass
class FlightLeg:
    leg: int
    grid_step: int
    roles: list[str]           # per drone: anchor or auxiliary
    predicted: np.ndarray      # [N, 2] int (row, col)
    flown: np.ndarray          # [N, 2] int: the measured position snapped to its cell


def read_flight_log(path: str | Path) -> list[FlightLeg]:
    """The legs of a galopp-fly CSV flight log (hw/executor.cpp, Executor::log_leg), in order."""
    rows: dict[int, dict[int, dict]] = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        need = {"leg", "grid_step", "drone", "role", "predicted_r", "predicted_c", "flown_r", "flown_c"}
        if not reader.fieldnames or not need <= set(reader.fieldnames):
            raise SystemExit(f"render: {path}: not a galopp-fly flight log (columns {sorted(need)} expected)")
        for row in reader:
            rows.setdefault(int(row["leg"]), {})[int(row["drone"])] = row
    if not rows:
        raise SystemExit(f"render: {path}: no legs (the flight aborted before leg 0?)")
    legs = []
    n = len(rows[min(rows)])
    for k in sorted(rows):
        by_drone = rows[k]
        if sorted(by_drone) != list(range(n)):
            raise SystemExit(f"render: {path}: leg {k} has drones {sorted(by_drone)}, expected 0..{n - 1}")
        d = [by_drone[i] for i in range(n)]
        legs.append(FlightLeg(leg=k, grid_step=int(d[0]["grid_step"]), roles=[r["role"] for r in d],
                              predicted=np.array([[int(r["predicted_r"]), int(r["predicted_c"])] for r in d]),
                              flown=np.array([[int(r["flown_r"]), int(r["flown_c"])] for r in d])))
    return legs


def flight_episode(flight_log: str | Path, cfg, policy, seed: int = 0, sampled: bool = False,
                   name: str | None = None) -> Episode:
    """A flight as an Episode of one frame per leg: positions are the flown cells; staleness,
    localization, links and rewards come from replaying the flight's simulator (cfg, policy,
    seed: galopp-fly's), which must predict every logged leg."""
    legs = read_flight_log(flight_log)
    sim = record_episode(cfg, policy, legs[-1].grid_step, seed, 0, sampled, name)
    n = len(sim.is_anchor)
    roles = ["anchor" if a else "auxiliary" for a in sim.is_anchor]
    if legs[0].roles != roles:
        raise SystemExit(f"render: {flight_log}: drones {legs[0].roles}, but the config has {roles}: "
                         "pass the flight's config (--config / --set num_agents, num_anchors)")
    steps = np.array([leg.grid_step for leg in legs])
    for leg in legs:
        replayed = sim.positions[leg.grid_step]
        if not (leg.predicted == replayed).all():
            raise SystemExit(f"render: {flight_log}: leg {leg.leg} (grid step {leg.grid_step}) predicted cells "
                             f"{leg.predicted.tolist()}, the replay of {sim.policy} with seed {seed} gives "
                             f"{replayed.tolist()}: pass the flight's config, policy and --seed")
    # Frame k's reward: the simulator's rewards of grid steps (g_{k-1}, g_k].
    cum = np.cumsum(sim.rewards)
    rewards = np.diff(np.concatenate([[0.0], cum[steps]]))
    return Episode(policy=f"{sim.policy} flight", map_name=sim.map_name, obstacles=sim.obstacles,
                   is_anchor=sim.is_anchor, rmax=sim.rmax, episode_length=sim.episode_length,
                   positions=np.stack([leg.flown for leg in legs]).reshape(len(legs), n, 2),
                   localized=sim.localized[steps], adjacency=sim.adjacency[steps], staleness=sim.staleness[steps],
                   rewards=rewards, grid_steps=steps)


class FrameDrawer:
    """One figure whose artists are updated per step (for the GIF and the PNG frames)."""

    def __init__(self, ep: Episode, trail: int = 30, dpi: int = 100, size_in: tuple[float, float] = (6.4, 6.2),
                 vmax: float | None = None):
        self.ep, self.trail = ep, trail
        vmax = staleness_scale(ep) if vmax is None else vmax
        H, W = ep.obstacles.shape
        self.fig = plt.figure(figsize=size_in, dpi=dpi)
        self.ax = self.fig.add_axes([0.06, 0.2, 0.74, 0.72])
        cax = self.fig.add_axes([0.83, 0.2, 0.03, 0.72])
        self.image = self.ax.imshow(self._masked(0), cmap=STALENESS_CMAP, vmin=0, vmax=vmax,
                                    interpolation="nearest", origin="upper")
        cb = self.fig.colorbar(self.image, cax=cax)
        cb.set_label(f"staleness -R (steps since seen; Rmax = {ep.rmax:g})")
        self.ax.set_xlim(-0.5, W - 0.5)
        self.ax.set_ylim(H - 0.5, -0.5)
        self.ax.set_xlabel("column (cells)")
        self.ax.set_ylabel("row (cells)")
        n = len(ep.is_anchor)
        unit = "steps" if ep.grid_steps is None else "legs"
        self.trail_color = np.array([ANCHOR_TRAIL if a else AUXILIARY_TRAIL for a in ep.is_anchor])
        self.trails = LineCollection([], linewidths=2.2, zorder=2, capstyle="round")
        self.links = LineCollection([], colors=[LINK_COLOR], linewidths=2.0, zorder=3)
        self.ax.add_collection(self.trails)
        self.ax.add_collection(self.links)
        self.anchors = self.ax.scatter([], [], marker="*", s=260, c=[ANCHOR_COLOR], edgecolors="white",
                                       linewidths=0.6, zorder=5)
        self.auxiliaries = self.ax.scatter([], [], marker="^", s=130, linewidths=1.8, zorder=5)
        self.title = self.ax.set_title("")
        handles = [Line2D([], [], marker="*", ls="", ms=13, color=ANCHOR_COLOR, mec="white", label="anchor"),
                   Line2D([], [], marker="^", ls="", ms=10, color=AUXILIARY_COLOR, label="auxiliary, localized"),
                   Line2D([], [], marker="^", ls="", ms=10, mfc="none", mec=AUXILIARY_COLOR, mew=1.8,
                          label="auxiliary, unlocalized"),
                   Line2D([], [], color=LINK_COLOR, lw=2, label="communication link"),
                   Line2D([], [], color=ANCHOR_TRAIL, lw=2.2, label=f"anchor trail ({trail} {unit})"),
                   Line2D([], [], color=AUXILIARY_TRAIL, lw=2.2, label=f"auxiliary trail ({trail} {unit})"),
                   Line2D([], [], marker="s", ls="", ms=9, color="black", label="obstacle")]
        self.fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False,
                        bbox_to_anchor=(0.5, 0.0))
        self.n = n

    def _masked(self, t: int) -> np.ma.MaskedArray:
        return np.ma.masked_array(self.ep.staleness[t], mask=self.ep.obstacles)

    def draw(self, t: int):
        ep = self.ep
        self.image.set_data(self._masked(t))
        p = ep.positions[t]
        xy = np.stack([p[:, 1], p[:, 0]], axis=1).astype(float)  # (col, row) = (x, y)
        segs, cols = [], []
        t0 = max(0, t - self.trail)
        for i in range(self.n):
            for s in range(t0, t):
                a, b = ep.positions[s, i], ep.positions[s + 1, i]
                if (a == b).all():
                    continue
                alpha = 0.1 + 0.8 * (s - t0 + 1) / max(1, t - t0)  # older segments fade out
                segs.append([(a[1], a[0]), (b[1], b[0])])
                cols.append((*self.trail_color[i], alpha))
        self.trails.set_segments(segs)
        self.trails.set_color(cols if cols else [(0, 0, 0, 0)])
        links = [[xy[i], xy[j]] for i in range(self.n) for j in range(i + 1, self.n)
                 if ep.adjacency[t, i, j] or ep.adjacency[t, j, i]]
        self.links.set_segments(links)
        anc = ep.is_anchor
        self.anchors.set_offsets(xy[anc] if anc.any() else np.empty((0, 2)))
        aux = ~anc
        self.auxiliaries.set_offsets(xy[aux] if aux.any() else np.empty((0, 2)))
        loc = ep.localized[t][aux]
        self.auxiliaries.set_facecolors([AUXILIARY_COLOR if l else (1, 1, 1, 0) for l in loc])
        self.auxiliaries.set_edgecolors([AUXILIARY_COLOR] * int(aux.sum()))
        ret = ep.rewards[: t + 1].sum()
        if ep.grid_steps is None:
            self.title.set_text(f"{ep.policy} on {ep.map_name}: t = {t} / {ep.episode_length}, "
                                f"return so far {ret:,.0f}")
        else:
            self.title.set_text(f"{ep.policy} on {ep.map_name}: leg {t}, t = {ep.grid_steps[t]}, "
                                f"return {ret:,.0f}")
        return [self.image, self.trails, self.links, self.anchors, self.auxiliaries, self.title]

    def cell_to_pixel(self, row: float, col: float) -> tuple[int, int]:
        """(pixel row, pixel column) of a cell centre in the saved image (after a draw)."""
        self.fig.canvas.draw()
        x, y = self.ax.transData.transform((col, row))
        height = self.fig.get_size_inches()[1] * self.fig.dpi
        return int(round(height - y)), int(round(x))

    def save(self, t: int, path: Path) -> None:
        self.draw(t)
        with files.atomic_path(path) as tmp:
            self.fig.savefig(tmp, dpi=self.fig.dpi)

    def pixels(self, t: int) -> np.ndarray:
        """RGB uint8 [height, width, 3] of frame t, as saved."""
        self.draw(t)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


def staleness_scale(ep: Episode) -> float:
    """The colour bar's top: the episode's largest staleness rounded up to a multiple of 10
    (at most Rmax). With l = 7 on 30 x 30 maps the staleness stays far below Rmax = 400, and a
    scale to Rmax would leave every cell pale."""
    top = float(ep.staleness[:, ~ep.obstacles].max()) if ep.staleness.size else 0.0
    return min(ep.rmax, max(10.0, 10.0 * np.ceil(top / 10.0)))


def write_animation(ep: Episode, path: Path, every: int = 1, fps: int = 10, trail: int = 30, dpi: int = 80,
                    vmax: float | None = None) -> Path:
    drawer = FrameDrawer(ep, trail=trail, dpi=dpi, vmax=vmax)
    steps = list(range(0, ep.steps + 1, max(1, every)))
    if steps[-1] != ep.steps:
        steps.append(ep.steps)
    anim = animation.FuncAnimation(drawer.fig, drawer.draw, frames=steps, blit=False)
    writer = animation.FFMpegWriter(fps=fps) if path.suffix == ".mp4" else animation.PillowWriter(fps=fps)
    try:
        with files.atomic_path(path) as tmp:
            anim.save(tmp, writer=writer)
    finally:
        plt.close(drawer.fig)
    return path


def occupancy(ep: Episode, regions) -> list[dict]:
    """Per agent, the share of steps t = 1..S it spent in each region: regions is a list of
    (name, rule(row, col)), a cell taking the first rule it meets."""
    out = []
    for i in range(len(ep.is_anchor)):
        counts = {name: 0 for name, _ in regions}
        for r, c in ep.positions[1:, i]:
            name = next(n for n, rule in regions if rule(int(r), int(c)))
            counts[name] += 1
        total = max(1, ep.steps)
        out.append({name: counts[name] / total for name in counts})
    return out


def trajectory_figure(ep: Episode, path: Path, regions=None) -> None:
    """Every agent's path on the map, then one occupancy panel per agent (steps per cell)."""
    n = len(ep.is_anchor)
    H, W = ep.obstacles.shape
    unit = "steps" if ep.grid_steps is None else "legs"
    fig, axes = plt.subplots(1, n + 1, figsize=(3.1 * (n + 1), 3.6), squeeze=False)
    axes = axes[0]
    base = np.where(ep.obstacles, 0.0, 1.0)
    reds = plt.get_cmap("Reds")(np.linspace(0.6, 0.95, max(1, int(ep.is_anchor.sum()))))
    blues = plt.get_cmap("Blues")(np.linspace(0.55, 0.95, max(1, int((~ep.is_anchor).sum()))))
    agent_colors, ka, kx = [], 0, 0
    for a in ep.is_anchor:
        agent_colors.append(reds[ka] if a else blues[kx])
        ka, kx = ka + a, kx + (not a)
    shares = occupancy(ep, regions) if regions else None
    ax = axes[0]
    ax.imshow(base, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    for i in range(n):
        p = ep.positions[:, i]
        role = "anchor" if ep.is_anchor[i] else "auxiliary"
        ax.plot(p[:, 1], p[:, 0], color=agent_colors[i], lw=0.8, alpha=0.8, label=f"{role} {i}")
        ax.plot(p[0, 1], p[0, 0], "o", color=agent_colors[i], ms=5, mec="k", mew=0.5)
        ax.plot(p[-1, 1], p[-1, 0], "*" if ep.is_anchor[i] else "^", color=agent_colors[i], ms=9, mec="k", mew=0.5)
    ax.set_title(f"{ep.policy} on {ep.map_name}, {ep.steps} {unit}\n(o start, star/triangle end)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    occ_max = 1
    grids = []
    for i in range(n):
        g = np.zeros((H, W))
        np.add.at(g, (ep.positions[1:, i, 0], ep.positions[1:, i, 1]), 1)
        grids.append(g)
        occ_max = max(occ_max, g.max())
    norm = colors.LogNorm(vmin=1, vmax=occ_max)
    # Unvisited cells are transparent: the map beneath shows (white free, black obstacle).
    cmap = plt.get_cmap("magma_r").with_extremes(bad=(0, 0, 0, 0))
    im = None
    for i in range(n):
        ax = axes[i + 1]
        g = np.ma.masked_array(grids[i], mask=grids[i] == 0)
        ax.imshow(np.where(ep.obstacles, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        im = ax.imshow(g, cmap=cmap, norm=norm, interpolation="nearest")
        role = "anchor" if ep.is_anchor[i] else "auxiliary"
        title = f"{role} {i}"
        if shares:
            top = max(shares[i], key=shares[i].get)
            title += f": {100 * shares[i][top]:.0f}% in {top}"
        ax.set_title(title, fontsize=9)
    for ax in axes:
        ax.set_xlabel("column (cells)", fontsize=8)
        ax.set_xlim(-0.5, W - 0.5)
        ax.set_ylim(H - 0.5, -0.5)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("row (cells)", fontsize=8)
    cb = fig.colorbar(im, ax=list(axes[1:]), fraction=0.02, pad=0.01)
    cb.ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    cb.ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    cb.set_label(f"{unit} in the cell (log scale)", fontsize=8)
    try:
        with files.atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
        with files.atomic_path(path.with_suffix(".svg")) as tmp:
            fig.savefig(tmp, bbox_inches="tight")
    finally:
        plt.close(fig)


def two_room_regions():
    return [("left room", lambda r, c: c <= 9), ("right room", lambda r, c: c >= 20), ("corridor", lambda r, c: True)]


def quadrant_regions(H: int = 30, W: int = 30):
    h, w = H // 2, W // 2
    return [("north-west", lambda r, c: r < h and c < w), ("north-east", lambda r, c: r < h),
            ("south-west", lambda r, c: c < w), ("south-east", lambda r, c: True)]


def regions_for(map_name: str, H: int, W: int):
    """two_room: its two rooms (columns 0-9 and 20-29) and the hall with the corridor between
    them; any other map: its quadrants."""
    return two_room_regions() if map_name == "two_room" else quadrant_regions(H, W)


@files.exit_on_write_error("render")
def main(argv: list[str] | None = None) -> Episode:
    ap = argparse.ArgumentParser(prog="python3 -m galopp.render", description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", help="a training run: its policy.pt and config.yaml")
    ap.add_argument("--checkpoint", help="a policy.pt (or checkpoint.pt) for galopp / galopp-sampled")
    ap.add_argument("--config", help="YAML config (env keys; default: the run dir's config.yaml)")
    ap.add_argument("--set", action="append", default=[], help="env key=value (repeatable)")
    ap.add_argument("--policy", default=None,
                    help="galopp (argmax), galopp-sampled, rs, rsec or gs (default: galopp with a policy, else gs)")
    ap.add_argument("--seed", type=int, default=0, help="env seed (the evaluation's: 0)")
    ap.add_argument("--episode", type=int, default=0, help="the evaluation episode to draw")
    ap.add_argument("--steps", type=int, default=None, help="steps drawn (default T - 1)")
    ap.add_argument("--flight-log", default=None,
                    help="a galopp-fly CSV flight log: one frame per leg (--config, --set, --policy and --seed: "
                         "the flight's)")
    ap.add_argument("--every", type=int, default=1, help="one animation frame every this many steps")
    ap.add_argument("--fps", type=int, default=10)
    ap.add_argument("--trail", type=int, default=30, help="steps of each agent's fading trail")
    ap.add_argument("--frames", default=None, help="comma-separated steps saved as PNG (default: 4 spread over the episode)")
    ap.add_argument("--format", choices=["gif", "mp4"], default="gif", help="mp4 needs ffmpeg")
    ap.add_argument("--dpi", type=int, default=80, help="animation dpi (PNG frames: 100)")
    ap.add_argument("--vmax", default="episode",
                    help="top of the staleness colour bar: 'episode' (its largest staleness), 'rmax', or a number")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    checkpoint = a.checkpoint or (str(Path(a.run_dir) / "policy.pt") if a.run_dir else None)
    config = a.config or (str(Path(a.run_dir) / "config.yaml") if a.run_dir else None)
    name = a.policy or ("galopp" if checkpoint else "gs")
    if name in BASELINES:
        policy = name
    elif name in ("galopp", "galopp-sampled"):
        if not checkpoint:
            raise SystemExit(f"render: policy {name} needs --run-dir or --checkpoint")
        policy = galopp.load_policy(checkpoint, "cpu")
    else:
        raise SystemExit(f"render: --policy {name}: expected galopp, galopp-sampled, rs, rsec or gs")
    cfg = load_config(config, a.set)
    if a.flight_log:
        if a.steps is not None or a.episode != 0:
            raise SystemExit("render: --flight-log draws the flight's legs: no --steps or --episode")
        ep = flight_episode(a.flight_log, cfg, policy, a.seed, sampled=name == "galopp-sampled", name=name)
    else:
        ep = record_episode(cfg, policy, a.steps, a.seed, a.episode, sampled=name == "galopp-sampled", name=name)
    out = Path(a.out)
    files.make_directories(out)
    fmt = a.format
    if fmt == "mp4" and not shutil.which("ffmpeg"):
        print("render: ffmpeg not found, writing a GIF", file=sys.stderr)
        fmt = "gif"
    vmax = {"episode": None, "rmax": ep.rmax}.get(a.vmax)
    if vmax is None and a.vmax != "episode":
        try:
            vmax = float(a.vmax)
        except ValueError:
            raise SystemExit(f"render: --vmax {a.vmax}: expected 'episode', 'rmax' or a number")
    anim = write_animation(ep, out / f"episode.{fmt}", a.every, a.fps, a.trail, a.dpi, vmax)
    frames = ([int(x) for x in a.frames.split(",") if x] if a.frames is not None
              else sorted({0, ep.steps // 3, 2 * ep.steps // 3, ep.steps}))
    drawer = FrameDrawer(ep, trail=a.trail, vmax=vmax)
    for t in frames:
        if not 0 <= t <= ep.steps:
            raise SystemExit(f"render: --frames {t}: expected 0..{ep.steps}")
        drawer.save(t, out / f"frame_{t:04d}.png")
    plt.close(drawer.fig)
    H, W = ep.obstacles.shape
    regions = regions_for(ep.map_name, H, W)
    trajectory_figure(ep, out / "trajectory.png", regions)
    shares = occupancy(ep, regions)
    summary = {"policy": ep.policy, "map": ep.map_name, "seed": a.seed, "episode": a.episode, "steps": ep.steps,
               "episode_length": ep.episode_length, "return": ep.episode_return,
               "checkpoint": checkpoint if name not in BASELINES else None,
               "flight_log": a.flight_log,
               "grid_steps": ep.grid_steps.tolist() if ep.grid_steps is not None else None,
               "agents": [{"agent": i, "role": "anchor" if ep.is_anchor[i] else "auxiliary",
                           "localized_share": float(ep.localized[1:, i].mean()) if ep.steps else 1.0,
                           "regions": shares[i]} for i in range(len(ep.is_anchor))],
               "files": [anim.name] + [f"frame_{t:04d}.png" for t in frames] + ["trajectory.png", "trajectory.svg"]}
    files.atomic_write_text(out / "episode.json", json.dumps(summary, indent=1) + "\n")
    if not a.quiet:
        unit = "steps" if ep.grid_steps is None else "legs"
        print(f"render: {ep.policy} on {ep.map_name}, {ep.steps} {unit}, return {ep.episode_return:,.0f}: "
              f"{', '.join(summary['files'])} in {out}")
    return ep


if __name__ == "__main__":
    main()
