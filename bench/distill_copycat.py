"""Where does a distilled camera student miss its teacher?

The teacher (a state policy reading the camera env's critic group) flies (or, with `--flyer
student`, the student); each step the student's deterministic action is scored against the
teacher's (MSE) with the student's last-action slots as they are, zeroed, and shuffled across envs
(the copycat problem), beside the baseline of copying the previous action. The student's MSE is
also split by what its newest frame shows: no gate pixel at all ("blind"), or some ("sees"); and
the frame's lit pixels are counted (how large the gates appear on the flyer's path), and the
blind steps are shared out by the gate being flown to.

    python bench/distill_copycat.py --student RUN/model_49.pt --teacher TEACHER_RUN/model_149.pt
    python bench/distill_copycat.py --student RUN/model_99.pt --teacher TEACHER_RUN/model_149.pt --flyer student
    python bench/distill_copycat.py --student RUN/model_99.pt --teacher T/model_149.pt --set camera.fov_deg=150
"""

from __future__ import annotations

import argparse

import torch
import warp as wp
from tensordict import TensorDict

from warpquad.observation import width
from warpquad.playback import load_policy


def score(
    student: str,
    teacher: str,
    num_envs: int,
    steps: int,
    seed: int,
    flyer: str = "teacher",
    overrides: list[str] | None = None,
) -> dict[str, float]:
    torch.manual_seed(seed)
    st = load_policy(student, num_envs, "cpu", overrides)
    te = load_policy(teacher, 1, "cpu")
    env = st.env
    sees_last = st.cfg.camera.last_action
    obs = env.get_observations()
    slots = st.cfg.actor_slots()  # the actor vector's layout, in order
    start = width(slots[: [s.name for s in slots].index("last_action")]) if sees_last else 0
    last = slice(start, start + env.num_actions)
    sums = dict.fromkeys(("student", "zeroed", "shuffled", "copy"), 0.0)
    split = {"blind": [0.0, 0], "sees": [0.0, 0]}  # summed per-env MSE, env-steps
    executed, lit = [], []
    gates = env.num_gates
    by_gate = torch.zeros(2, gates)  # env-steps flying to gate g: all, blind
    prev = torch.zeros(env.num_envs, env.num_actions)
    with torch.inference_mode():
        for _ in range(steps):
            target = te.policy(TensorDict({"policy": obs["critic"]}, batch_size=[env.num_envs]))
            action = st.policy(obs)
            err = ((action - target) ** 2).mean(dim=1)
            sums["student"] += float(err.mean())
            lit_now = (obs["camera"][:, 0].flatten(1) > 0.0).sum(dim=1)  # the newest frame's lit pixels
            blind = lit_now == 0
            lit.append(lit_now)
            to_gate = env.target_gate.long()
            by_gate[0] += torch.bincount(to_gate, minlength=gates)[:gates]
            by_gate[1] += torch.bincount(to_gate[blind], minlength=gates)[:gates]
            for key, mask in (("blind", blind), ("sees", ~blind)):
                split[key][0] += float(err[mask].sum())
                split[key][1] += int(mask.sum())
            if sees_last:
                for key, fill in (("zeroed", torch.zeros_like(prev)), ("shuffled", None)):
                    probe = obs.clone()
                    probe["policy"][:, last] = (
                        fill if fill is not None else obs["policy"][torch.randperm(num_envs), last]
                    )
                    sums[key] += float(((st.policy(probe) - target) ** 2).mean())
            sums["copy"] += float(((prev - target) ** 2).mean())
            flown = target if flyer == "teacher" else action
            executed.append(target)
            prev = flown
            obs, _, _, _ = env.step(flown)
    out = {k: v / steps for k, v in sums.items() if sees_last or k in ("student", "copy")}
    for key, (total, count) in split.items():
        out[f"student_{key}"] = total / max(count, 1)
        out[f"share_{key}"] = count / (steps * num_envs)
    out["teacher_variance"] = float(torch.cat(executed).var(dim=0).mean())
    lit_all = torch.cat(lit).float()
    out["lit_px_median"] = float(lit_all.median())
    out["share_lit_1_to_4"] = float(((lit_all > 0) & (lit_all < 5)).float().mean())
    for g in range(gates):
        out[f"blind_to_gate_{g}"] = float(by_gate[1, g] / by_gate[0, g].clamp(min=1))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--student", required=True, help="a distillation run's model_<it>.pt")
    p.add_argument("--teacher", required=True, help="the teacher's model_<it>.pt")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--flyer", choices=("teacher", "student"), default="teacher", help="whose action the env executes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="env config: camera.fov_deg=150")
    args = p.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    r = score(args.student, args.teacher, args.num_envs, args.steps, args.seed, args.flyer, args.set)
    print(
        f"{args.student}: MSE to the teacher's action, the {args.flyer} flying"
        f" ({args.num_envs} envs x {args.steps} steps)"
    )
    for k, v in r.items():
        print(f"  {k:<17} {v:.4f}")


if __name__ == "__main__":
    main()
