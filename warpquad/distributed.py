"""Multi-process training under torchrun: ranks, devices, seeds, and the process group.

`torchrun --nproc_per_node=N train.py --task race_circle` starts N processes; each reads its
rank from the environment (WORLD_SIZE, RANK, LOCAL_RANK), steps its own `num_envs` envs on
`cuda:LOCAL_RANK` (Warp and torch both), seeds them with `seed + RANK`, and trains with
rsl-rl's multi-GPU PPO, which averages the gradients over the ranks (NCCL all-reduce) after
each minibatch. Only rank 0 prints, logs, plots and saves checkpoints.

On the CPU (tests, CPU-only hosts) the same PPO code path runs over a gloo process group.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from warpquad.errors import DeviceError


@dataclass(frozen=True)
class DistInfo:
    """This process's place in a torchrun launch (world_size 1: a plain single-process run)."""

    world_size: int = 1
    rank: int = 0
    local_rank: int = 0

    @classmethod
    def from_env(cls) -> DistInfo:
        """Read torchrun's WORLD_SIZE, RANK and LOCAL_RANK (absent: a single process)."""
        try:
            info = cls(
                int(os.getenv("WORLD_SIZE", "1")), int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))
            )
        except ValueError as e:
            raise DeviceError(f"bad torchrun environment (WORLD_SIZE/RANK/LOCAL_RANK): {e}") from None
        if info.world_size < 1 or not 0 <= info.rank < info.world_size or info.local_rank < 0:
            raise DeviceError(f"bad torchrun environment: {info}")
        return info

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the one process that prints, logs and saves."""
        return self.rank == 0

    def seed(self, base: int) -> int:
        """Per-rank seed: every rank's envs and policy noise differ."""
        return base + self.rank

    def device(self, requested: str) -> str:
        """The device of this rank: `cuda` becomes `cuda:LOCAL_RANK`; cpu stays cpu.

        An explicit `cuda:K` must match the local rank, as rsl-rl requires.
        """
        if not self.enabled:
            return requested
        dev = torch.device(requested)
        if dev.type == "cpu":
            return "cpu"
        if dev.index is not None and dev.index != self.local_rank:
            raise DeviceError(
                f"--device {requested} under torchrun: rank {self.rank} (local rank {self.local_rank}) runs on "
                f"cuda:{self.local_rank}; pass --device cuda"
            )
        if torch.cuda.is_available() and self.local_rank >= torch.cuda.device_count():
            raise DeviceError(
                f"local rank {self.local_rank} but only {torch.cuda.device_count()} GPU(s): "
                "use --nproc_per_node <= the number of GPUs"
            )
        return f"cuda:{self.local_rank}"


def init_cpu_process_group(info: DistInfo) -> None:
    """A gloo process group for CPU ranks (rsl-rl sets up NCCL itself for CUDA ranks)."""
    import torch.distributed as dist

    if info.enabled and not dist.is_initialized():
        dist.init_process_group(backend="gloo", rank=info.rank, world_size=info.world_size)


def shutdown_process_group() -> None:
    """Wait for every rank, then tear the process group down before the interpreter exits (a rank
    that left with its gloo group alive was once aborted, SIGABRT, at exit in CI)."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()


def all_reduce_stats(stats: torch.Tensor, best_column: int) -> None:
    """Sum the ranks' episode statistics in place (the best-lap column takes the minimum)."""
    import torch.distributed as dist

    best = stats[:, best_column].clone()
    dist.all_reduce(stats, op=dist.ReduceOp.SUM)
    dist.all_reduce(best, op=dist.ReduceOp.MIN)
    stats[:, best_column] = best
