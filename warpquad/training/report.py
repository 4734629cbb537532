"""What a run shows: the progress line, TensorBoard scalars, summary.json and curves.png.

Nothing here touches the env or the policy: each function takes the metrics dicts of
`Trainer.history` (env episode metrics plus the trainer's own bookkeeping) and writes them.
"""

from __future__ import annotations

import json
import math
import os
from datetime import datetime
from pathlib import Path
from typing import Any

import torch

# Bookkeeping, not learning progress: logged as the x axis (env_steps) or not at all.
_NOT_SCALARS = ("wall_s", "env_steps")


def new_run_dir(log_dir: str | Path, task_name: str) -> Path:
    """LOG_DIR/<task>/<timestamp>: one directory per run, sorted by start time."""
    return Path(log_dir) / task_name / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")


def describe_device(device: str) -> str:
    """The device as summary.json reports it (GPU name, or CPU core count)."""
    dev = torch.device(device)
    if dev.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(dev)})"
    return f"cpu ({os.cpu_count()} cores)"


def _finite(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# -- TensorBoard ----------------------------------------------------------------------------


def summary_writer(run_dir: Path) -> Any:
    """TensorBoard writer, or None (with a warning) where tensorboard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("warning: tensorboard is not installed; no TensorBoard logs for this run")
        return None
    return SummaryWriter(log_dir=str(run_dir), flush_secs=10)


def scalar_tag(key: str) -> str:
    """TensorBoard tag of a metric: grouped keys ("Episode_Reward/progress") keep their group,
    the others go under train/."""
    return key if "/" in key else f"train/{key}"


def log_scalars(writer: Any, metrics: dict) -> None:
    """One iteration's finite float metrics, against env steps (NaN: no episode finished)."""
    if writer is None:
        return
    for k, v in metrics.items():
        if isinstance(v, float) and math.isfinite(v) and k not in _NOT_SCALARS:
            writer.add_scalar(scalar_tag(k), v, metrics["env_steps"])


# -- the progress line ----------------------------------------------------------------------


def progress_line(m: dict, last_it: int, steps_per_s: float, eta_s: float) -> str:
    """One iteration in one line; task metrics appear only where the env reported them."""
    parts = [
        f"it {m['iteration'] + 1:>4}/{last_it}",
        f"steps {m['env_steps'] / 1e6:6.2f}M",
        f"{steps_per_s / 1e3:6.1f}k/s",
        f"eta {eta_s:5.0f}s",
        f"len {m.get('episode_length', math.nan):6.1f}",
        f"ret {m.get('episode_return', math.nan):7.2f}",
    ]
    for key, label, fmt in (
        ("crash_rate", "crash", ".3f"),
        ("distance_to_target_mean", "dist", ".3f"),
        ("final_distance", "final", ".3f"),
        ("gates_passed_mean", "gates", ".2f"),
    ):
        if key in m:
            parts.append(f"{label} {m[key]:{fmt}}")
    parts += [f"std {m['action_std']:.2f}", f"collect {m['collect_s']:.2f}s learn {m['learn_s']:.2f}s"]
    if m.get("nan_resets"):
        parts.append(f"nan_resets {int(m['nan_resets'])}")
    return " | ".join(parts)


# -- end of run -----------------------------------------------------------------------------


def final_metrics(history: list[dict], env_keys: list[str]) -> dict:
    """The last iteration's env metrics (`env_keys`), whatever the task reports."""
    last = history[-1] if history else {}
    return {k: last[k] for k in env_keys if k in last}


def write_summary(run_dir: Path, summary: dict, history: list[dict], title: str = "") -> None:
    """summary.json (NaN written as null) and the curves PNG of `history`."""
    with open(run_dir / "summary.json", "w") as f:
        json.dump(_finite(summary), f, indent=2)
    plot_curves(history, run_dir / "curves.png", title=title)


def plot_curves(history: list[dict], path: Path, title: str = "") -> None:
    """Training curves against env steps, like the recipe's figures."""
    try:
        import matplotlib
    except ImportError:
        print("warning: matplotlib is not installed; no curves.png")
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    last = history[-1]
    race = "gates_passed_mean" in last
    steps = [h.get("env_steps", 0) / 1e6 for h in history]
    panels = [
        ("crash_rate", "crash_rate"),
        ("distance_to_target_mean", "distance_to_target_mean (m)"),
        ("episode_length", "episode length (steps)"),
        ("episode_return", "episode return"),
    ]
    if race:
        panels[2] = ("gates_passed_mean", "gates_passed_mean (per episode)")
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels, strict=True):
        ax.plot(steps, [h.get(key, math.nan) for h in history])
        if key == "distance_to_target_mean" and not race:
            ax.plot(steps, [h.get("final_distance", math.nan) for h in history], label="final_distance")
            ax.legend(fontsize=8)
        ax.set_xlabel("env steps (M)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
