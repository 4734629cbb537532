"""Load a trained policy and roll it out deterministically (used by play.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from warpquad.config import TaskConfig, apply_overrides, from_dict, to_dict
from warpquad.env import QuadEnv, WarpEnv
from warpquad.tasks import env_from_config
from warpquad.training import CheckpointError, checkpoint_config, load_checkpoint, make_runner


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
    data = apply_overrides(to_dict(cfg), [f"num_envs={num_envs}", *(overrides or [])])
    cfg = from_dict(TaskConfig, data)
    env = env_from_config(cfg, device)
    runner = make_runner(env, cfg, device)
    try:
        runner.alg.load(ckpt, {"actor": True, "critic": True}, strict=True)
    except RuntimeError as e:
        raise CheckpointError(f"{path} does not fit task '{cfg.task}': {str(e).splitlines()[0]}") from None
    return LoadedPolicy(cfg, env, runner, runner.get_inference_policy(device), path)


@dataclass
class RolloutResult:
    steps: int
    episodes: dict[str, float]
    crashed: bool
    returns: list[float] = field(default_factory=list)


def rollout(lp: LoadedPolicy, steps: int, recorder=None) -> RolloutResult:
    """Run the deterministic policy for `steps` policy steps from a fresh reset."""
    env = lp.env
    obs, _ = env.reset()
    env.episode_stats(clear=True)
    crashed = False
    ep_return = torch.zeros(env.num_envs)
    returns: list[float] = []
    if recorder is not None and isinstance(env, QuadEnv):
        recorder.log_world_box(env.cfg.termination.world_low, env.cfg.termination.world_high)
    with torch.inference_mode():
        for t in range(steps):
            actions = lp.policy(obs)
            obs, rew, done, extras = env.step(actions)
            ep_return += rew.cpu()
            terminated = done.bool() & ~extras["time_outs"].bool()
            crashed = crashed or bool(terminated[0])
            for i in torch.nonzero(done.cpu()).flatten().tolist():
                returns.append(float(ep_return[i]))
                ep_return[i] = 0.0
            if recorder is not None:
                _record(recorder, env, t, actions[0], float(rew[0]), bool(done[0]))
    return RolloutResult(steps=steps, episodes=env.episode_stats(), crashed=crashed, returns=returns)


def _record(recorder, env: WarpEnv, t: int, action: torch.Tensor, reward: float, done: bool) -> None:
    qpos = env.sim.qpos[0].cpu().numpy()
    if isinstance(env, QuadEnv):
        recorder.log_target(np.asarray(env.target))
        recorder.log_step(t, qpos[:3], qpos[3:7], action.cpu().numpy(), env.motor_commands[0].cpu().numpy(), reward)
    else:  # cart-pole: cart on x, pole attitude about y
        angle = float(qpos[1])
        quat = np.array([np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0])
        recorder.log_step(t, np.array([qpos[0], 0.0, 0.0]), quat, action.cpu().numpy(), None, reward)
    if done:
        recorder.new_episode()


def export(lp: LoadedPolicy) -> list[Path]:
    """Write ONNX and TorchScript policies (observation normaliser included) beside the checkpoint."""
    out = lp.checkpoint.parent / "exported"
    lp.runner.export_policy_to_jit(str(out), "policy.pt")
    lp.runner.export_policy_to_onnx(str(out), "policy.onnx")
    return [out / "policy.pt", out / "policy.onnx"]
