"""Does a distilled camera student copy its last-action input (the copycat problem)?

The teacher (a state policy reading the camera env's critic group) flies; each step the student's
deterministic action is scored against the teacher's (MSE) with the student's last-action slots as
they are, zeroed, and shuffled across envs, beside the baseline of copying the previous action.

    python bench/distill_copycat.py --student RUN/model_49.pt --teacher TEACHER_RUN/model_149.pt
"""

from __future__ import annotations

import argparse

import torch
import warp as wp
from tensordict import TensorDict

from warpquad.observation import width
from warpquad.playback import load_policy


def score(student: str, teacher: str, num_envs: int, steps: int, seed: int) -> dict[str, float]:
    torch.manual_seed(seed)
    st = load_policy(student, num_envs, "cpu")
    te = load_policy(teacher, 1, "cpu")
    env = st.env
    sees_last = st.cfg.camera.last_action
    obs = env.get_observations()
    slots = st.cfg.actor_slots()  # the actor vector's layout, in order
    start = width(slots[: [s.name for s in slots].index("last_action")]) if sees_last else 0
    last = slice(start, start + env.num_actions)
    sums = dict.fromkeys(("student", "zeroed", "shuffled", "copy"), 0.0)
    executed = []
    prev = torch.zeros(env.num_envs, env.num_actions)
    with torch.inference_mode():
        for _ in range(steps):
            target = te.policy(TensorDict({"policy": obs["critic"]}, batch_size=[env.num_envs]))
            sums["student"] += float(((st.policy(obs) - target) ** 2).mean())
            if sees_last:
                for key, fill in (("zeroed", torch.zeros_like(prev)), ("shuffled", None)):
                    probe = obs.clone()
                    probe["policy"][:, last] = (
                        fill if fill is not None else obs["policy"][torch.randperm(num_envs), last]
                    )
                    sums[key] += float(((st.policy(probe) - target) ** 2).mean())
            sums["copy"] += float(((prev - target) ** 2).mean())
            executed.append(target)
            prev = target
            obs, _, _, _ = env.step(target)
    out = {k: v / steps for k, v in sums.items() if sees_last or k in ("student", "copy")}
    out["teacher_variance"] = float(torch.cat(executed).var(dim=0).mean())
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--student", required=True, help="a distillation run's model_<it>.pt")
    p.add_argument("--teacher", required=True, help="the teacher's model_<it>.pt")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    r = score(args.student, args.teacher, args.num_envs, args.steps, args.seed)
    print(f"{args.student}: MSE to the teacher's action on its flights ({args.num_envs} envs x {args.steps} steps)")
    for k, v in r.items():
        print(f"  {k:<17} {v:.4f}")


if __name__ == "__main__":
    main()
