"""Plot env throughput against num_envs from `bench/throughput.py --json` files, one panel per device.

python bench/plot_throughput.py results/throughput_cpu.jsonl results/throughput_cuda.jsonl -o docs/throughput.png
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", type=Path)
    p.add_argument("-o", "--output", type=Path, default=Path("docs/throughput.png"))
    p.add_argument("--task", default="hover")
    args = p.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_device: dict[str, list[dict]] = defaultdict(list)
    for path in args.files:
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r["task"] == args.task:
                by_device[r.get("device_name", r["device"])].append(r)
    fig, axes = plt.subplots(1, len(by_device), figsize=(5.5 * len(by_device), 4), squeeze=False)
    series = (
        ("fused_env_steps_per_s", "hand-fused single kernel (ceiling)", ":"),
        ("raw_env_steps_per_s", "raw mujoco-warp (same substeps)", "--"),
        ("env_steps_per_s", "warpquad env.step", "-"),
    )
    for ax, (device, rows) in zip(axes[0], by_device.items(), strict=True):
        rows = sorted(rows, key=lambda r: r["num_envs"])
        n = [r["num_envs"] for r in rows]
        for key, label, style in series:
            if all(key in r for r in rows):
                ax.plot(n, [r[key] for r in rows], style, marker="o", label=label)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("num_envs")
        ax.set_ylabel(f"env steps/s ({rows[0]['substeps']} physics substeps each)")
        ax.set_title(device, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(f"{args.task}: env throughput against num_envs")
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=90)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
