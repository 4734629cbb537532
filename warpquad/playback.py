"""Load a trained policy and roll it out deterministically (used by play.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from warpquad.config import TaskConfig, apply_overrides
from warpquad.env import WarpEnv
from warpquad.schema import to_dict
from warpquad.tasks import config_from_dict, env_from_config
from warpquad.tasks.quad import QuadEnv
from warpquad.tasks.race import RaceEnv
from warpquad.training import checkpoint_config, load_checkpoint, load_weights, make_runner


@dataclass
class LoadedPolicy:
    cfg: TaskConfig
    env: WarpEnv
    runner: OnPolicyRunner
    policy: torch.nn.Module
    checkpoint: Path


def load_policy(path: str | Path, num_envs: int, device: str, overrides: list[str] | None = None) -> LoadedPolicy:
    """Build the checkpoint's env with `num_envs` envs and its deterministic policy."""
    path = Path(path)
    ckpt = load_checkpoint(path)
    cfg = checkpoint_config(path, ckpt)
    # A distilled student flies as any policy: PPO's runner, no teacher needed.
    data = apply_overrides(to_dict(cfg), [f"num_envs={num_envs}", "distillation.teacher=null", *(overrides or [])])
    cfg = config_from_dict(data)
    env = env_from_config(cfg, device)
    runner = make_runner(env, cfg, device)
    load_weights(runner.alg, ckpt, path, env, cfg.task, optimizer=False)
    return LoadedPolicy(cfg, env, runner, runner.get_inference_policy(device), path)


@dataclass
class RolloutResult:
    steps: int
    episodes: dict[str, float]
    crashed: bool
    gates_passed: int = 0
    laps: int = 0
    lap_times_s: list[float] = field(default_factory=list)
    # Env 0's trajectory (quadcopter tasks): position (m) and speed (m/s) after the reset and after
    # each step; the events below index into it.
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    speeds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    passes: list[tuple[int, int]] = field(default_factory=list)
    """(index, gate) of each gate pass."""
    crashes: list[int] = field(default_factory=list)
    """Index of the last position before each crash."""
    resets: list[int] = field(default_factory=list)
    """Index of the first position of each episode after the first."""
    camera: np.ndarray | None = None
    """Env 0's newest camera frame after the reset and after each step (steps + 1 x H x W), with a camera."""


def rollout(lp: LoadedPolicy, steps: int, recorder=None) -> RolloutResult:
    """Run the deterministic policy for `steps` policy steps from a fresh reset.

    Env 0 is followed (and recorded): crash, and for races its gates, laps and lap times.
    """
    env = lp.env
    race = isinstance(env, RaceEnv)
    obs, _ = env.reset()
    env.episode_stats(clear=True)
    crashed = False
    gates_total = 0
    lap_times: list[float] = []
    lap_start = 0
    d0 = False
    quad = isinstance(env, QuadEnv)
    positions: list[np.ndarray] = []
    speeds: list[float] = []
    passes: list[tuple[int, int]] = []
    crashes: list[int] = []
    resets: list[int] = []
    camera = race and env.cfg.camera.enabled
    frames: list[np.ndarray] = [obs["camera"][0, 0].cpu().numpy()] if camera else []
    if quad:
        _track_point(env, positions, speeds)
    if recorder is not None and isinstance(env, QuadEnv):
        recorder.log_world_box(*env.world_box)
        if race:
            plane = env.cfg.race.gate_mode == "plane"
            recorder.log_track(env.track, env.cfg.race.gate_border if plane else 0.0)
    with torch.inference_mode():
        for t in range(steps):
            prev_target = int(env.target_gate[0]) if race else 0
            prev_passed = int(env.gates_passed[0]) if race else 0
            prev_pos = env.view.qpos[0, :3].cpu().numpy()  # a crash resets env 0: mark it where it was
            actions = lp.policy(obs)
            obs, rew, done, extras = env.step(actions)
            d0 = bool(done[0])
            crash0 = d0 and not bool(extras["time_outs"][0])
            crashed = crashed or crash0
            if recorder is not None and race:
                if not d0 and int(env.target_gate[0]) != prev_target:
                    recorder.log_pass(env.view.qpos[0, :3].cpu().numpy())
                if crash0:
                    recorder.log_crash(prev_pos)
            if race:
                passed = int(env.episode_gates[0]) if d0 else int(env.gates_passed[0])
                new_pass = passed > 0 and (d0 or int(env.target_gate[0]) != prev_target)
                if new_pass and passed % env.num_gates == 0 and passed // env.num_gates > len(lap_times):
                    lap_times.append((t + 1 - lap_start) * env.step_dt)
                    lap_start = t + 1
                if passed > prev_passed:  # at a pass that ends the episode, mark it where env 0 was
                    passes.append((t if d0 else t + 1, prev_target))
                if d0:
                    gates_total += passed
                    lap_start = t + 1
            if camera:
                frames.append(obs["camera"][0, 0].cpu().numpy())
            if quad:
                _track_point(env, positions, speeds)
                if crash0:
                    crashes.append(t)
                if d0:
                    resets.append(t + 1)
            if recorder is not None:
                _record(recorder, env, t, actions[0], float(rew[0]), d0)
    if race and not d0:
        gates_total += int(env.gates_passed[0])
    return RolloutResult(
        steps=steps,
        episodes=env.episode_stats(),
        crashed=crashed,
        gates_passed=gates_total,
        laps=len(lap_times),
        lap_times_s=lap_times,
        positions=np.array(positions).reshape(-1, 3),
        speeds=np.array(speeds),
        passes=passes,
        crashes=crashes,
        resets=resets,
        camera=np.stack(frames) if camera else None,
    )


def _track_point(env: QuadEnv, positions: list[np.ndarray], speeds: list[float]) -> None:
    """Append env 0's position and speed."""
    positions.append(env.view.qpos[0, :3].cpu().numpy().astype(np.float64))
    speeds.append(float(np.linalg.norm(env.view.qvel[0, :3].cpu().numpy())))


def _record(recorder, env: WarpEnv, t: int, action: torch.Tensor, reward: float, done: bool) -> None:
    qpos = env.view.qpos[0].cpu().numpy()
    if isinstance(env, QuadEnv):
        if isinstance(env, RaceEnv):
            recorder.log_target_gate(int(env.target_gate[0]), env.track)
            if env.cfg.camera.enabled:
                recorder.log_camera(env.camera_frames(0))
        else:
            recorder.log_target(np.asarray(env.target))
        speed = float(np.linalg.norm(env.view.qvel[0, :3].cpu().numpy()))
        recorder.log_step(
            t, qpos[:3], qpos[3:7], action.cpu().numpy(), env.motor_commands[0].cpu().numpy(), reward, speed
        )
    else:  # cart-pole: cart on x, pole attitude about y
        angle = float(qpos[1])
        quat = np.array([np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0])
        recorder.log_step(t, np.array([qpos[0], 0.0, 0.0]), quat, action.cpu().numpy(), None, reward, 0.0)
    if done:
        recorder.new_episode()


def export(lp: LoadedPolicy) -> list[Path]:
    """Write TorchScript, ONNX and C99 policies (observation normaliser included) beside the
    checkpoint, and `observation.txt`: what each input column of them is."""
    from warpquad.export_c import export_c
    from warpquad.observation import describe, width

    out = lp.checkpoint.parent / "exported"
    lp.runner.export_policy_to_jit(str(out), "policy.pt")
    lp.runner.export_policy_to_onnx(str(out), "policy.onnx")
    layout = out / "observation.txt"
    if lp.cfg.has_camera:  # the CNN actor: its 1-D input, then the frames (no C export of convolutions)
        slots, cam = lp.cfg.actor_slots(), lp.cfg.camera
        head = f"Actor input 'obs' of task '{lp.cfg.task}' ({width(slots)} floats, SI units):"
        frames = (
            f"Actor input 'camera': {cam.frames} x {cam.height} x {cam.width} floats, frames newest first, "
            f"row 0 at the top; 1 where a gate's {'inner edge' if cam.mode == 'edges' else 'frame'} is seen, "
            f"else 0 ({cam.fov_deg:g} deg horizontal field of view, tilted up {cam.tilt_deg:g} deg)."
        )
        layout.write_text("\n".join([head, *describe(slots), frames]) + "\n")
        print("export: no C export for a camera policy (its actor has convolutions); TorchScript and ONNX only")
        return [out / "policy.pt", out / "policy.onnx", layout]
    slots = lp.cfg.actor_slots()
    head = f"Observation of task '{lp.cfg.task}' ({width(slots)} floats, SI units), the input of every export:"
    layout.write_text("\n".join([head, *describe(slots)]) + "\n")
    return [out / "policy.pt", out / "policy.onnx", layout, *export_c(lp.policy, lp.cfg, out, lp.checkpoint)]
