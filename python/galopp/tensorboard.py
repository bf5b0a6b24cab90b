"""TensorBoard scalars of a `galopp train` run, written while it goes.

    python -m galopp.tensorboard RUN_DIR [--poll-s 1.0] [--once] [--until-stdin-closes]

Follows RUN_DIR/metrics.jsonl (one JSON line per update, flushed by the C++ trainer) and
RUN_DIR/evals.csv (the evaluations against GS at the train key eval_every) and writes
their values with torch.utils.tensorboard's SummaryWriter into event files in RUN_DIR, so
that ``tensorboard --logdir runs/`` shows every run under its directory name. The x axis is
env_steps. Tags (one point per update, except episode_return and disconnection_pct, which
exist for the updates that finished episodes):

  train/episode_return, train/disconnection_pct       (updates that finished episodes)
  losses/policy_loss, losses/value_loss, losses/entropy, losses/approx_kl, losses/clipfrac,
  losses/explained_variance, losses/grad_norm, charts/lr, charts/sps,
  time/env_s, time/inference_s, time/learn_s           (every update)
  eval/<policy>/r_avg, eval/<policy>/r_std, eval/<policy>/disconnection_pct,
  eval/<policy>/worst_staleness_max                    (policy: galopp, galopp-sampled, gs)

GS is evaluated once per run (its row has env_steps 0); its values are also written at the
step of every mark, so that it draws as a flat reference line beside the policy's curves.

`galopp train` starts this follower itself (train key ``tensorboard: auto|on|off``,
train/tensorboard_follower.cpp) with its stdin on a pipe, and closes the pipe at the end of
the run; the follower then reads what is left, flushes and exits. A killed run closes the
pipe too, so no follower outlives its run. Started by hand, it runs until Ctrl-C (SIGINT)
or SIGTERM, then does the same. When the trainer rewrites a log on --resume (it
trims the rows after the checkpoint and replaces the file), the follower deletes its own
event files and writes the run again from the new file, so every update has one point.

The event files are tensorboard's own stream, written by its writer thread; an error there (a
full disk) surfaces at the next flush and ends the follower with one line naming the file,
exit status 2 (galopp.files; GALOPP_FAIL_WRITES selects the event files as the other writes).
"""
from __future__ import annotations

import argparse
import csv
import glob
import io
import json
import os
import select
import signal
import sys
import time

from . import files

NO_TENSORBOARD = 3  # exit status when torch.utils.tensorboard cannot be imported
EVENT_SUFFIX = ".galopp"  # our event files: events.out.tfevents.*.galopp

# metrics.jsonl key -> tag (the C++ trainer's UpdateLog, train/run_log.h).
UPDATE_TAGS = {
    "episode_return": "train/episode_return",
    "disconnection_pct": "train/disconnection_pct",
    "policy_loss": "losses/policy_loss",
    "value_loss": "losses/value_loss",
    "entropy": "losses/entropy",
    "approx_kl": "losses/approx_kl",
    "clipfrac": "losses/clipfrac",
    "explained_variance": "losses/explained_variance",
    "grad_norm": "losses/grad_norm",
    "lr": "charts/lr",
    "sps": "charts/sps",
    "env_s": "time/env_s",
    "inference_s": "time/inference_s",
    "learn_s": "time/learn_s",
}
# evals.csv columns (train/eval_marks.h) and the ones written.
EVAL_COLUMNS = ("env_steps", "train_seconds", "policy", "episodes", "r_avg", "r_std", "worst_staleness_max",
                "disconnection_pct", "eval_seconds")
EVAL_FIELDS = ("r_avg", "r_std", "disconnection_pct", "worst_staleness_max")


class _Tail:
    """Complete lines appended to a file since the last read; notices a replaced file."""

    def __init__(self, path):
        self.path = path
        self.inode = None
        self.offset = 0
        self.partial = b""

    def read(self):
        """Returns (replaced, lines): replaced is True when the file was swapped or truncated."""
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False, []
        replaced = self.inode is not None and (st.st_ino != self.inode or st.st_size < self.offset)
        if replaced or self.inode is None:
            self.inode, self.offset, self.partial = st.st_ino, 0, b""
        if st.st_size == self.offset:
            return replaced, []
        with open(self.path, "rb") as f:
            f.seek(self.offset)
            data = f.read()
        self.offset += len(data)
        data = self.partial + data
        lines = data.split(b"\n")
        self.partial = lines.pop()  # a line still being written
        return replaced, [line.decode("utf-8", "replace") for line in lines if line.strip()]


class Follower:
    def __init__(self, run_dir):
        self.run_dir = run_dir
        self.metrics = _Tail(os.path.join(run_dir, "metrics.jsonl"))
        self.evals = _Tail(os.path.join(run_dir, "evals.csv"))
        self.writer = None
        self.gs = None  # the GS reference row of evals.csv
        self.points = 0
        self._open()

    def _open(self):
        for path in glob.glob(os.path.join(self.run_dir, "events.out.tfevents.*" + EVENT_SUFFIX)):
            os.remove(path)
        from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415 (main checked it imports)

        pattern = os.path.join(self.run_dir, "events.out.tfevents.*" + EVENT_SUFFIX)
        try:
            self.writer = SummaryWriter(log_dir=self.run_dir, filename_suffix=EVENT_SUFFIX, flush_secs=5)
        except OSError as e:
            raise files.WriteError.of(pattern, e) from e
        # The file the writer thread appends to (tensorboard's EventFileWriter names it).
        event_writer = getattr(self.writer.file_writer, "event_writer", None)
        self.event_file = getattr(event_writer, "_file_name", pattern)
        self.gs = None

    def _flush(self, close: bool = False):
        """The writer's flush (or close), which raises what its thread met writing the event
        file, as a files.WriteError naming the file."""
        files.fail_if_injected(self.event_file)
        try:
            if close:
                self.writer.close()
            else:
                self.writer.flush()
        except OSError as e:
            raise files.WriteError.of(self.event_file, e) from e

    def _restart(self):
        """A log was replaced (a resume): write the run again from both files."""
        self._flush(close=True)
        self._open()
        self.metrics.__init__(self.metrics.path)
        self.evals.__init__(self.evals.path)

    def poll(self):
        """Reads what the trainer appended since the last call; returns how many lines."""
        replaced_m, lines_m = self.metrics.read()
        replaced_e, lines_e = self.evals.read()
        if replaced_m or replaced_e:
            self._restart()
            _, lines_m = self.metrics.read()
            _, lines_e = self.evals.read()
        for line in lines_m:
            self._update(line)
        for line in lines_e:
            self._eval(line)
        if lines_m or lines_e:
            self._flush()
        return len(lines_m) + len(lines_e)

    def _update(self, line):
        try:
            row = json.loads(line)
            step = int(row["env_steps"])
        except (ValueError, KeyError, TypeError):
            return  # a torn line
        for key, tag in UPDATE_TAGS.items():
            value = row.get(key)
            if isinstance(value, (int, float)):
                self.writer.add_scalar(tag, float(value), step)
                self.points += 1

    def _eval(self, line):
        if line.startswith("env_steps,"):
            return  # the header
        fields = next(csv.reader(io.StringIO(line)))
        if len(fields) != len(EVAL_COLUMNS):
            return
        row = dict(zip(EVAL_COLUMNS, fields))
        try:
            step = int(row["env_steps"])
            values = {k: float(row[k]) for k in EVAL_FIELDS}
        except ValueError:
            return
        if row["policy"] == "gs":
            self.gs = values
            self._write_eval("gs", values, step)
            return
        self._write_eval(row["policy"], values, step)
        if self.gs is not None and row["policy"] == "galopp":
            self._write_eval("gs", self.gs, step)  # the reference line at this mark

    def _write_eval(self, policy, values, step):
        for k, v in values.items():
            self.writer.add_scalar(f"eval/{policy}/{k}", v, step)
            self.points += 1

    def close(self):
        self.poll()
        self._flush(close=True)


def _stdin_closed(timeout_s):
    """Waits up to timeout_s; True once the launcher has closed our stdin (or died)."""
    ready, _, _ = select.select([sys.stdin], [], [], timeout_s)
    return bool(ready) and not os.read(sys.stdin.fileno(), 4096)


@files.exit_on_write_error("galopp.tensorboard")
def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m galopp.tensorboard", description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--until-stdin-closes", action="store_true",
                    help="stop (after a last read) when stdin reaches its end: how galopp train stops the follower")
    ap.add_argument("--poll-s", type=float, default=1.0, help="seconds between reads of the logs")
    ap.add_argument("--once", action="store_true", help="write what the logs hold now and exit")
    args = ap.parse_args(argv)
    try:
        import torch.utils.tensorboard  # noqa: F401  (needs the tensorboard package)
    except ImportError as e:
        print(f"galopp.tensorboard: cannot import torch.utils.tensorboard: {e}", file=sys.stderr)
        return NO_TENSORBOARD
    files.make_directories(args.run_dir)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    follower = Follower(args.run_dir)
    print("ready", flush=True)  # galopp train (tensorboard: on) waits for this line
    try:
        while not args.once and not stop:
            follower.poll()
            if args.until_stdin_closes:
                if _stdin_closed(args.poll_s):
                    break
            else:
                time.sleep(args.poll_s)
    finally:
        follower.close()
    print(f"galopp.tensorboard: {follower.points} points in {args.run_dir}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
