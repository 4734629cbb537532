"""mujoco-warp model and batched data, world shards, and graph capture of the env step.

Options chosen by measurement for a single free-flying body (16k worlds, graph-captured, 2-core
CPU; see BENCHMARKS.md): the default `put_data` buffers ran 0.11M world-steps/s, `nconmax=0,
njmax=0` with four motor actuators 0.33M, and the same with the thrust written to
`xfrc_applied` 0.52M (0.64M with contacts and constraints disabled in the MJCF). A quadcopter
in free flight has no contacts (the floor is a termination), so warpquad allocates no contact
or constraint rows and actuates through `xfrc_applied`.

Shards (CPU): Warp runs a CPU kernel on one thread, so one graph keeps one core busy. The
worlds can be split into contiguous shards, each a view of the same arrays (no copies), each
captured as its own graph and replayed by its own thread; Warp releases the GIL while a CPU
graph runs, so the shards step in parallel. On CUDA there is one shard: one graph per step.

Trap (mujoco-warp 4.0.0): with `njmax=0` and the Euler integrator's `eulerdamp` on, `mjw.step`
leaves qpos/qvel unchanged; the MJCF assets therefore set `<flag eulerdamp="disable"/>`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import mujoco_warp as mjw
import torch
import warp as wp

from warpquad.errors import DeviceError


def warp_device(device: str) -> str:
    """Warp device name for a torch device string ("cpu", "cuda", "cuda:1")."""
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise DeviceError(f"unknown device '{device}' (use cpu or cuda[:N])") from None
    if dev.type == "cpu":
        return "cpu"
    if dev.type != "cuda":
        raise DeviceError(f"unsupported device '{device}' (use cpu or cuda)")
    if not torch.cuda.is_available() or not wp.is_cuda_available():
        raise DeviceError(f"device '{device}' requested but no CUDA GPU is available (use --device cpu)")
    return f"cuda:{dev.index or 0}"


@dataclasses.dataclass(frozen=True)
class Shard:
    """Worlds [lo, hi) of a batch: `data` views the simulator's arrays for those worlds only."""

    lo: int
    hi: int
    model: mjw.Model
    data: mjw.Data
    full: bool
    index: int = 0

    @property
    def n(self) -> int:
        return self.hi - self.lo

    def view(self, a: wp.array) -> wp.array:
        """The shard's rows of a per-world array (the array itself for the whole batch)."""
        return a if self.full else a[self.lo : self.hi]


def num_cpu_shards(num_worlds: int, threads: int, min_worlds: int) -> int:
    """How many shards a CPU batch is split into (`threads` 0: one per core, at most 8)."""
    threads = threads or min(os.cpu_count() or 1, 8)
    return max(1, min(threads, num_worlds // min_worlds))


def _per_world_fields(mjm: mujoco.MjModel) -> list[str]:
    """Names of the Data arrays whose first axis is the world (found by growing nworld)."""
    a = mjw.make_data(mjm, nworld=1, nconmax=0, njmax=0)
    b = mjw.make_data(mjm, nworld=2, nconmax=0, njmax=0)
    names = []
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        # Empty arrays (features the model does not use) have nothing to split.
        if isinstance(x, wp.array) and x.size > 0 and x.shape[0] == 1 and y.shape[0] == 2:
            names.append(f.name)
    return names


class Simulator:
    """A batch of `num_worlds` copies of one MJCF model on one device.

    Args:
        mjcf: Path to the MJCF file, or a compiled `mujoco.MjModel`.
        num_worlds: Number of parallel worlds (envs).
        device: Torch device string; Warp runs on the matching device.
        physics_dt: Overrides the MJCF timestep (s).
        num_shards: CPU only: contiguous world shards stepped by parallel threads (CUDA: 1).
        per_world: Model fields given one row per world (`put_model` batch sizes), e.g. the
            `body_mass` of domain randomisation; each shard's model views its own rows.
    """

    def __init__(
        self,
        mjcf: str | Path | mujoco.MjModel,
        num_worlds: int,
        device: str,
        physics_dt: float,
        num_shards: int = 1,
        per_world: tuple[str, ...] = (),
    ) -> None:
        self.device = device
        self.wp_device = warp_device(device)
        if isinstance(mjcf, mujoco.MjModel):
            self.mjm = mjcf
        else:
            self.mjm = mujoco.MjModel.from_xml_path(str(mjcf))
        self.mjm.opt.timestep = physics_dt
        self.num_worlds = num_worlds
        if self.wp_device != "cpu":
            num_shards = 1
        num_shards = max(1, min(num_shards, num_worlds))
        self.per_world = per_world
        with wp.ScopedDevice(self.wp_device):
            self.model = mjw.put_model(self.mjm, batch_sizes={f: num_worlds for f in per_world})
            self.data = mjw.make_data(self.mjm, nworld=num_worlds, nconmax=0, njmax=0)
            self.shards = self._split(num_shards)
        self.qpos = wp.to_torch(self.data.qpos)
        self.qvel = wp.to_torch(self.data.qvel)
        self._pool = ThreadPoolExecutor(max_workers=num_shards - 1) if num_shards > 1 else None

    @property
    def whole(self) -> Shard:
        """All worlds as one shard (resets and other launches outside the step)."""
        return Shard(0, self.num_worlds, self.model, self.data, True)

    def _split(self, k: int) -> list[Shard]:
        if k == 1:
            return [self.whole]
        fields = _per_world_fields(self.mjm)
        bounds = [round(i * self.num_worlds / k) for i in range(k + 1)]
        shards = []
        for i, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
            views = {f: getattr(self.data, f)[lo:hi] for f in fields}
            model = dataclasses.replace(self.model, **{f: getattr(self.model, f)[lo:hi] for f in self.per_world})
            data = dataclasses.replace(self.data, nworld=hi - lo, **views)
            shards.append(Shard(lo, hi, model, data, False, i))
        return shards

    def step(self, shard: Shard | None = None) -> None:
        """One physics step of every world, or of one shard (call inside `launch` callables)."""
        s = shard or self.whole
        mjw.step(s.model, s.data)

    def capture(
        self,
        fn: Callable[[Shard], None],
        use_graph: bool = True,
        epilogue: Callable[[], None] | None = None,
    ) -> Callable[[], None]:
        """Return a callable that runs `fn(shard)` for every shard, then `epilogue()`.

        With graphs, each shard's launches are one Warp graph (the epilogue joins shard 0's
        graph when there is a single shard, so CUDA replays exactly one graph per step); shards
        replay in parallel threads. `fn` is run once before capture so that every module is
        loaded. Kernel arguments are frozen at capture time: buffers must be allocated before
        and never reallocated.
        """
        single = len(self.shards) == 1

        def run_all() -> None:
            with wp.ScopedDevice(self.wp_device):
                for s in self.shards:
                    fn(s)
                if epilogue:
                    epilogue()

        run_all()
        if not use_graph:
            return run_all
        graphs = []
        with wp.ScopedDevice(self.wp_device):
            for s in self.shards:
                with wp.ScopedCapture(device=self.wp_device) as capture:
                    fn(s)
                    if single and epilogue:
                        epilogue()
                graphs.append(capture.graph)
        # A graph keeps raw pointers to every array its launches were given, and nothing else
        # keeps the arrays alive: the replay holds `fn` (and with it whatever `fn` closes over)
        # so that no captured buffer is freed while the graph can still be replayed.
        if single:
            graph = graphs[0]

            def replay() -> None:
                wp.capture_launch(graph)

            replay.keep_alive = (fn, epilogue)  # type: ignore[attr-defined]
            return replay

        def replay_shards() -> None:
            self.each_shard(lambda s: wp.capture_launch(graphs[s.index]))
            if epilogue:
                with wp.ScopedDevice(self.wp_device):
                    epilogue()

        replay_shards.keep_alive = (fn, epilogue)  # type: ignore[attr-defined]
        return replay_shards

    def each_shard(self, fn: Callable[[Shard], None]) -> None:
        """Run `fn(shard)` for every shard, shard 0 on this thread and the others on the pool's."""
        futures = [self._pool.submit(fn, s) for s in self.shards[1:]] if self._pool else []
        fn(self.shards[0])
        for f in futures:
            f.result()

    def synchronize(self) -> None:
        wp.synchronize_device(self.wp_device)
