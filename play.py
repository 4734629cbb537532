"""Roll out a trained warpquad policy deterministically and record it with Rerun.

python play.py --checkpoint runs/hover/<run>/model_99.pt --rrd hover.rrd
python play.py --checkpoint runs/hover/<run>/model_99.pt --export
python play.py --checkpoint runs/race_circle/<run>/model_149.pt --episodes 100 --perturb all --json robust.json
python play.py --checkpoint runs/race_circle/<run>/model_149.pt --episodes 0 --plot lap.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from warpquad.cli import add_override_argument, fail, pick_device
from warpquad.errors import ConfigError
from warpquad.evaluation import PERTURBATIONS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="model_<it>.pt of a run")
    p.add_argument("--steps", type=int, default=1200, help="policy steps to roll out (1200 = 24 s at 50 Hz)")
    p.add_argument("--num-envs", type=int, default=1, help="parallel rollouts (env 0 is recorded)")
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--rrd", default=None, help="write the Rerun recording to this file")
    out.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    p.add_argument("--export", action="store_true", help="write TorchScript, ONNX and C99 policies into <run>/exported")
    p.add_argument("--json", default=None, help="also write the metrics to this JSON file")
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE.png",
        help="draw the rollout (top and side view) to this file (with a camera also FILE_camera.png, its frames)",
    )
    p.add_argument("--track", default=None, help="race tasks: fly this track instead (name or YAML file)")
    p.add_argument(
        "--episodes",
        "--eval-episodes",
        dest="episodes",
        type=int,
        default=100,
        help="then N deterministic episodes at once (one per env): success, gates, crashes, laps; 0: skip",
    )
    p.add_argument(
        "--perturb",
        action="append",
        default=None,
        metavar="NAME|FILE",
        help=f"evaluate under this perturbation set (repeatable; 'all': every named set): {', '.join(PERTURBATIONS)}, "
        "or a YAML file with randomize:/controller: sections (default: nominal)",
    )
    p.add_argument(
        "--start",
        choices=["random", "pose"],
        default="random",
        help="race evaluation episodes start at random gates or at the track's start pose (perturbed)",
    )
    add_override_argument(p, "for the rollout, e.g. --set hover.target_index=1 (repeatable)")
    args = p.parse_args(argv)
    try:
        from warpquad.evaluation import evaluate, start_overrides
        from warpquad.playback import export, load_policy, rollout
        from warpquad.tasks.race.config import track_overrides
        from warpquad.training import checkpoint_config, load_checkpoint

        device = pick_device(args.device)
        overrides = list(args.overrides)
        if args.track:
            # The track replaces whatever the policy trained on: one track, a list or generated ones.
            overrides += track_overrides(args.track)
        cfg = checkpoint_config(Path(args.checkpoint), load_checkpoint(args.checkpoint))
        race = cfg.task == "race"
        # The rollout flies the nominal vehicle, whatever randomisation the policy trained under; a
        # race, one episode as long as the rollout from the track's start pose, as a race is flown.
        rollout_overrides = start_overrides(cfg, "pose" if race else "random")
        if race:
            seconds = args.steps * cfg.sim.physics_dt * cfg.sim.substeps
            rollout_overrides.append(f"termination.episode_length_s={seconds}")
        rollout_overrides += overrides
        lp = load_policy(args.checkpoint, args.num_envs, device, rollout_overrides)
        if race and lp.env.num_tracks > 1:  # a lap, a plot and a recording are of one track
            raise ConfigError(
                f"this checkpoint flies {lp.env.num_tracks} tracks: play one with play.py --track NAME|FILE "
                "(bench/track_eval.py --courses train evaluates it on all of them)"
            )
        if args.export:
            for path in export(lp):
                print(f"exported {path}")
        recorder = None
        if args.rrd or args.spawn:
            from warpquad.viz import RerunRecorder

            recorder = RerunRecorder(args.rrd, args.spawn, lp.env.step_dt)
        result = rollout(lp, args.steps, recorder)
        if recorder is not None:
            recorder.close()
        if args.plot:
            from warpquad.lapplot import plot_rollout

            plot_rollout(args.plot, result, lp.env, lp.cfg.task)
            if result.camera is not None:
                from warpquad.lapplot import plot_camera_strip

                strip = Path(args.plot)
                plot_camera_strip(strip.with_name(strip.stem + "_camera.png"), result.camera, lp.env.step_dt)
        evaluation = {}
        perturb = args.perturb or ["nominal"]
        if "all" in perturb:
            perturb = list(PERTURBATIONS)
        if args.episodes > 0:
            for name in perturb:
                evaluation[name] = evaluate(Path(args.checkpoint), device, args.episodes, overrides, name, args.start)
    except Exception as e:  # noqa: BLE001
        return fail(e)
    ep = result.episodes
    metrics = {
        "task": lp.cfg.task,
        "steps": result.steps,
        "seconds": result.steps * lp.env.step_dt,
        "episodes_finished": ep["episodes"],
        "crashed": result.crashed,
        **{k: ep[k] for k in ("crash_rate", "distance_to_target_mean", "final_distance", "episode_length") if k in ep},
    }
    if race:
        metrics.update(
            track=lp.env.track.name,
            gates_passed=result.gates_passed,
            laps=result.laps,
            lap_times_s=[round(t, 3) for t in result.lap_times_s],
        )
    if evaluation:
        metrics["evaluation"] = evaluation
    for k, v in metrics.items():
        if k != "evaluation":
            print(f"{k:>26}: {v}")
    for name, ev in evaluation.items():
        print(f"evaluation '{name}' ({ev['episodes']} episodes of {ev['episode_s']:.0f} s from {args.start} starts):")
        for k, v in ev.items():
            if k not in ("episodes", "episode_s", "perturbation", "start"):
                print(f"{k:>26}: {v}")
    if args.rrd:
        print(f"recording: {args.rrd}")
    if args.json:
        Path(args.json).write_text(json.dumps(metrics, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
