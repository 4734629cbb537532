"""How often a Beta policy gives up before it crashes.

rsl-rl's Beta head takes alpha, beta = softplus(raw) + 1. Where the actor's raw outputs are all
far below zero, every action dimension is Beta(1, 1): the uniform. The deterministic action is
then the midpoint of the range, with zero body rates, and softplus's gradient there is
sigmoid(raw), about 0. PPO drives a head there by itself where every sampled action failed (it
does so without an entropy bonus too); `ppo.beta_floor` keeps it off (BENCHMARKS.md, issue 25).

The script flies a race checkpoint deterministically, one episode per env, from the start pose.
It uses the checkpoint's own courses (`--courses train`) or one track (`--track`). A step counts as
collapsed when every alpha and beta is within `--tol` of 1. An episode counts as collapsed when
`--min-steps` such steps come in a row.

It reports the crashes, how many of them came after a collapse and how long before the crash it
began (the lead), and how many episodes collapsed and still did not crash.

    python bench/action_collapse.py --checkpoint RUN/model_999.pt --courses train --episodes 4096
    python bench/action_collapse.py --checkpoint RUN/model_999.pt --track heldout/course40_907000
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from warpquad.cli import add_override_argument, fail, pick_device
from warpquad.errors import ConfigError


def collapse_mask(raw: torch.Tensor, tol: float) -> torch.Tensor:
    """Per env, whether the Beta head's raw output (n x 2 x A: alpha's row, then beta's) puts every
    alpha and beta within `tol` of 1."""
    return (F.softplus(raw) < tol).flatten(1).all(dim=1)


def collapse_stats(lp, min_steps: int = 5, tol: float = 1e-3) -> dict:
    """Fly `lp` (warpquad.playback.LoadedPolicy of a race checkpoint with a Beta head) for one episode
    per env; its crashes, the collapses before them and the collapses of episodes that did not crash."""
    from rsl_rl.modules.distribution import BetaDistribution

    from warpquad.evaluation import race_episode_ends
    from warpquad.tasks.race.env import RaceEnv

    env, actor = lp.env, lp.runner.alg.actor
    if not isinstance(env, RaceEnv):
        raise ConfigError(f"{lp.checkpoint} is a '{lp.cfg.task}' checkpoint: this needs a race checkpoint")
    if not isinstance(getattr(actor, "distribution", None), BetaDistribution):
        raise ConfigError(f"{lp.checkpoint}: the actor has no Beta head (policy.distribution), nothing can collapse")
    n = env.num_envs
    obs, _ = env.reset()
    open_course = ~env.env_loop  # each env's first episode's course (they change at a respawn)
    num_gates = env.env_num_gates.clone()
    done_at = np.full(n, -1)
    crashed = np.zeros(n, dtype=bool)
    run = np.zeros(n, dtype=np.int64)
    first = np.full(n, -1)  # first step of each env's first collapse of min_steps steps
    collapsed_steps = live_steps = 0
    with torch.inference_mode():
        for t in range(env.max_episode_length):
            live = done_at < 0
            if not live.any():
                break
            low = collapse_mask(actor.mlp(actor.get_latent(obs)), tol).cpu().numpy() & live
            collapsed_steps += int(low.sum())
            live_steps += int(live.sum())
            run = np.where(low, run + 1, 0)
            now = (run == min_steps) & (first < 0)
            first[now] = t - min_steps + 1
            obs, _, done, extras = env.step(lp.policy(obs))
            new = done.bool() & torch.as_tensor(live, device=done.device)
            crash, _ = race_episode_ends(env, new, extras["time_outs"].bool(), open_course, num_gates)
            crashed |= crash.cpu().numpy()
            done_at[new.cpu().numpy()] = t
    after = crashed & (first >= 0) & (first <= done_at)
    lead_s = (done_at[after] - first[after] + 1) * env.step_dt
    q = (lambda p: float(np.percentile(lead_s, p))) if lead_s.size else (lambda p: None)
    return {
        "checkpoint": str(lp.checkpoint),
        "episodes": n,
        "episode_s": env.max_episode_length * env.step_dt,
        "min_steps": min_steps,
        "tol": tol,
        "crashes": int(crashed.sum()),
        "crash_rate": float(crashed.mean()),
        "crashes_after_collapse": int(after.sum()),
        "crashes_after_collapse_0_5s": int((lead_s >= 0.5).sum()),
        "lead_s_p25": q(25),
        "lead_s_median": q(50),
        "lead_s_p75": q(75),
        "no_crash_collapsed": int((~crashed & (first >= 0)).sum()),
        "no_crash": int((~crashed).sum()),
        "collapsed_step_share": collapsed_steps / max(live_steps, 1),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="model_<it>.pt of a race run with Beta actions")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--track", default=None, metavar="NAME|FILE", help="fly this track from its start pose")
    where.add_argument("--courses", choices=["train"], default=None, help="the checkpoint's own generated courses")
    p.add_argument("--episodes", type=int, default=100, help="deterministic episodes, one per env")
    p.add_argument("--episode-s", type=float, default=20.0, help="episode length in s")
    p.add_argument("--min-steps", type=int, default=5, help="collapsed steps in a row that make a collapse")
    p.add_argument("--tol", type=float, default=1e-3, help="alpha and beta within this of 1 count as collapsed")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda when usable)")
    add_override_argument(p, "for the rollout (repeatable)")
    p.add_argument("--json", default=None, help="also write the result to this JSON file")
    args = p.parse_args(argv)
    try:
        from warpquad.evaluation import OWN_COURSES, start_overrides
        from warpquad.playback import load_policy
        from warpquad.tasks.race.config import track_overrides
        from warpquad.training import checkpoint_config, load_checkpoint

        if args.episodes < 1 or args.min_steps < 1 or not args.episode_s > 0 or not args.tol > 0:
            raise ConfigError("--episodes and --min-steps must be >= 1, --episode-s and --tol > 0")
        path = Path(args.checkpoint)
        cfg = checkpoint_config(path, load_checkpoint(path))
        if cfg.task != "race":
            raise ConfigError(f"{path} is a '{cfg.task}' checkpoint: this needs a race checkpoint")
        # As bench/track_eval.py flies it: the nominal vehicle, from the start pose (perturbed); on its
        # own courses drawn uniformly, whatever sampling it trained with.
        overrides = [
            *start_overrides(cfg, "pose"),
            f"termination.episode_length_s={args.episode_s}",
            *(track_overrides(args.track) if args.track else OWN_COURSES),
        ]
        lp = load_policy(path, args.episodes, pick_device(args.device), [*overrides, *args.overrides])
        result = collapse_stats(lp, args.min_steps, args.tol)
        if args.json:
            try:
                Path(args.json).write_text(json.dumps(result, indent=2))
            except OSError as e:
                raise ConfigError(f"cannot write {args.json}: {e.strerror}") from None
    except Exception as e:  # noqa: BLE001
        return fail(e)
    r = result
    lead = (
        "-"
        if r["lead_s_median"] is None
        else f"{r['lead_s_median']:.2f} s ({r['lead_s_p25']:.2f}-{r['lead_s_p75']:.2f})"
    )
    print(f"{r['checkpoint']}: {r['episodes']} episodes of {r['episode_s']:g} s, {args.track or 'its own courses'}")
    print(f"  crashes: {r['crashes']} ({100 * r['crash_rate']:.1f}%)")
    print(
        f"  after a collapse: {r['crashes_after_collapse']} "
        f"({r['crashes_after_collapse_0_5s']} with a lead of 0.5 s or more); lead median {lead}"
    )
    print(f"  collapsed and did not crash: {r['no_crash_collapsed']} of {r['no_crash']}")
    print(f"  collapsed steps: {100 * r['collapsed_step_share']:.2f}% of the steps flown")
    return 0


if __name__ == "__main__":
    sys.exit(main())
