"""mujoco-warp model and batched data, torch views, and graph capture of the env step.

Options chosen by measurement for a single free-flying body (16k worlds, graph-captured, 2-core
CPU; see BENCHMARKS.md): the default `put_data` buffers ran 0.11M world-steps/s, `nconmax=0,
njmax=0` with four motor actuators 0.33M, and the same with the thrust written to
`xfrc_applied` 0.52M (0.64M with contacts and constraints disabled in the MJCF). A quadcopter
in free flight has no contacts (the floor is a termination), so warpquad allocates no contact
or constraint rows and actuates through `xfrc_applied`.

Trap (mujoco-warp 4.0.0): with `njmax=0` and the Euler integrator's `eulerdamp` on, `mjw.step`
leaves qpos/qvel unchanged; the MJCF assets therefore set `<flag eulerdamp="disable"/>`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import mujoco_warp as mjw
import torch
import warp as wp


def warp_device(device: str) -> str:
    """Warp device name for a torch device string ("cpu", "cuda", "cuda:1")."""
    dev = torch.device(device)
    if dev.type == "cpu":
        return "cpu"
    if dev.type != "cuda":
        raise ValueError(f"unsupported device '{device}' (use cpu or cuda)")
    if not torch.cuda.is_available() or not wp.is_cuda_available():
        raise RuntimeError(f"device '{device}' requested but no CUDA GPU is available (use --device cpu)")
    return f"cuda:{dev.index or 0}"


class Simulator:
    """A batch of `num_worlds` copies of one MJCF model on one device.

    Args:
        mjcf: Path to the MJCF file, or a compiled `mujoco.MjModel`.
        num_worlds: Number of parallel worlds (envs).
        device: Torch device string; Warp runs on the matching device.
        physics_dt: Overrides the MJCF timestep (s).
    """

    def __init__(self, mjcf: str | Path | mujoco.MjModel, num_worlds: int, device: str, physics_dt: float) -> None:
        self.device = device
        self.wp_device = warp_device(device)
        if isinstance(mjcf, mujoco.MjModel):
            self.mjm = mjcf
        else:
            self.mjm = mujoco.MjModel.from_xml_path(str(mjcf))
        self.mjm.opt.timestep = physics_dt
        self.num_worlds = num_worlds
        with wp.ScopedDevice(self.wp_device):
            self.model = mjw.put_model(self.mjm)
            self.data = mjw.make_data(self.mjm, nworld=num_worlds, nconmax=0, njmax=0)
        self.qpos = wp.to_torch(self.data.qpos)
        self.qvel = wp.to_torch(self.data.qvel)

    def step(self) -> None:
        """One physics step of every world (call inside `launch` callables)."""
        mjw.step(self.model, self.data)

    def capture(self, fn: Callable[[], None], use_graph: bool = True) -> Callable[[], None]:
        """Return a callable that runs `fn`'s launches: a replayed Warp graph, or eagerly.

        `fn` is run once before capture so that every module is loaded. Kernel arguments are
        frozen at capture time: buffers must be allocated before and never reallocated.
        """
        with wp.ScopedDevice(self.wp_device):
            fn()
            if not use_graph:

                def eager() -> None:
                    with wp.ScopedDevice(self.wp_device):
                        fn()

                return eager
            with wp.ScopedCapture(device=self.wp_device) as capture:
                fn()
        graph = capture.graph

        def replay() -> None:
            wp.capture_launch(graph)

        return replay

    def synchronize(self) -> None:
        wp.synchronize_device(self.wp_device)
