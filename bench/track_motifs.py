"""How often a task's generated courses hold a motif of a named track: a dive into a low gate
followed by a sharp turn (split_s's first leg drops 2.63 m over 12 m to a gate 1.05 m up, then
turns 128 degrees into a hairpin), a split-S pair, or a small gate met far off its axis (the held-out
misses of issue 25).

Per training level, prints how many of its courses have a leg that drops more than --drop, how
many have one that drops more than --drop to a gate below --below and then turns more than --turn
degrees, how many hold a split-S pair (two gates one above the other), and how many have a gate of
at most --small m met more than --off degrees off its axis. Then, for each --track, its legs, its
split-S pairs and the gate met farthest off its axis. With --checkpoint (a run with
`race.track_sampling: failures`), also how often that run's hard-example replay draws each motif
course at the checkpoint, relative to drawing its level's courses alike.

    python bench/track_motifs.py --task race_random_plane --track split_s
    python bench/track_motifs.py --task race_random_plane --drop 1.5 --below 1.2 --turn 90
    python bench/track_motifs.py --checkpoint runs/race_random_plane/<run>/model_599.pt
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from warpquad.cli import fail
from warpquad.curriculum import failure_weights
from warpquad.errors import CheckpointError, ConfigError
from warpquad.tasks import load_task_config
from warpquad.trackgen import generate_track, split_s_pairs
from warpquad.tracks import Track, load_track
from warpquad.training import checkpoint_config, load_checkpoint


def legs(track: Track) -> list[tuple[float, float, float]]:
    """(drop m, height of the gate it ends at m, turn after that gate deg) of every leg that is
    not a split-S pair's dive and is followed by another leg."""
    pos = np.array([g.position for g in track.gates])
    n = len(pos)
    out = []
    for i in range(n if track.loop else n - 2):
        a, b, c = pos[i], pos[(i + 1) % n], pos[(i + 2) % n]
        if np.allclose(a[:2], b[:2]) or np.allclose(b[:2], c[:2]):
            continue  # a split-S pair: the dive, or the leg into its top gate (its exit turns back)
        h1, h2 = math.atan2(b[1] - a[1], b[0] - a[0]), math.atan2(c[1] - b[1], c[0] - b[0])
        turn = abs((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)
        out.append((float(a[2] - b[2]), float(b[2]), math.degrees(turn)))
    return out


def off_axis(track: Track) -> list[tuple[float, float]]:
    """(angle deg, opening width m) of every gate reached by a leg from the previous gate (a loop's
    gate 0 too), other than a split-S pair's dive: the angle in the horizontal plane between the
    leg's heading and the gate's axis (its local x, the direction of travel through it)."""
    pos = np.array([g.position for g in track.gates])
    n = len(pos)
    dives = set(split_s_pairs(track))
    out = []
    for i in range(1, n + 1 if track.loop else n):
        if (i - 1, i % n) in dives:
            continue
        a, b = pos[i - 1], pos[i % n]
        w, x, y, z = track.gates[i % n].quat  # MuJoCo's order
        axis = math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))  # heading of the rotated x axis
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        off = abs((axis - heading + math.pi) % (2 * math.pi) - math.pi)
        out.append((math.degrees(off), float(track.gates[i % n].size[0])))
    return out


def replay_counts(checkpoint: str) -> tuple[list, np.ndarray, np.ndarray]:
    """A hard-example replay run's levels, decayed per-course counts and draw weights."""
    ckpt = load_checkpoint(Path(checkpoint))
    cfg = checkpoint_config(Path(checkpoint), ckpt)
    if cfg.race.track_sampling != "failures":
        raise ConfigError(f"{checkpoint}: not a run with race.track_sampling=failures")
    counts = np.asarray(ckpt["env_state"]["curriculum"]["track_counts"])
    return cfg.race.generator, counts, failure_weights(counts, cfg.race.track_floor)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="race_random_plane")
    p.add_argument("--track", action="append", default=[], help="a named track or YAML file to list")
    p.add_argument("--drop", type=float, default=2.0, help="m")
    p.add_argument("--below", type=float, default=1.4, help="m")
    p.add_argument("--turn", type=float, default=120.0, help="deg")
    p.add_argument("--small", type=float, default=0.7, help="m: the widest opening that counts as small")
    p.add_argument("--off", type=float, default=50.0, help="deg off the gate's axis")
    p.add_argument("--checkpoint", help="a hard-example replay run's checkpoint: its draw rate of each motif course")
    args = p.parse_args(argv)
    counts = weights = None  # a replay run's, with --checkpoint
    try:
        if args.checkpoint:
            levels, counts, weights = replay_counts(args.checkpoint)
        else:
            levels = load_task_config(args.task, []).race.generator
    except (ConfigError, CheckpointError) as e:
        return fail(e)
    motif_name = f"... into a gate below {args.below} m, then a turn > {args.turn} deg"
    off_name = f"a gate <= {args.small} m met > {args.off} deg off its axis"
    head = f"{args.checkpoint or args.task}: courses with a dive > {args.drop} m | {motif_name}"
    print(f"{head} | a split-S | {off_name}")
    first = 0  # the level's first course in the run's track list
    for k, g in enumerate(levels):
        dives, splits, offs, motif = 0, 0, 0, []
        for j in range(g.num_tracks):
            track = generate_track(g, g.seed + j)
            ls = legs(track)
            dives += any(d > args.drop for d, _, _ in ls)
            splits += bool(split_s_pairs(track))
            offs += any(a > args.off and width <= args.small for a, width in off_axis(track))
            if any(d > args.drop and z < args.below and t > args.turn for d, z, t in ls):
                motif.append(j)
        kind = f"{g.preset or 'custom'}, {'loops' if g.loop else 'open'}"
        n = g.num_tracks
        print(f"  level {k} ({kind}): {dives} / {n} | {len(motif)} / {n} | {splits} / {n} | {offs} / {n}")
        if counts is not None and motif:
            w = weights[first : first + g.num_tracks]
            rate = w / w.mean()  # 1: as often as a uniform draw within the level
            for j in motif:
                eps, wins = counts[first + j]
                print(
                    f"    course {j}: drawn {rate[j]:.2f}x uniform (level median {np.median(rate):.2f}x), "
                    f"decayed episodes {eps:.1f}, successes {wins:.1f}"
                )
        first += g.num_tracks
    for spec in args.track:
        track = load_track(spec)
        print(f"{spec}: legs as (drop m, gate height m, next turn deg):")
        for d, z, t in legs(track):
            print(f"  {d:6.2f} {z:6.2f} {t:7.1f}")
        worst = max(off_axis(track), default=(0.0, 0.0))
        far = f"{worst[0]:.0f} deg ({worst[1]:.2f} m gate)"
        print(f"  split-S pairs {len(split_s_pairs(track))}; farthest off a gate's axis: {far}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
