"""An FPV gate camera in Warp kernels: what a body-fixed pinhole camera sees of the gates' frames.

The image is the one of "Demonstrating Agile Flight from Pixels without State Estimation" (Geles et
al., RSS 2024): the gates alone, as binary pixels, which a few kernels draw without a renderer.
- `mode: mask`: a pixel is 1 where it sees a gate's frame (the border ring around the opening);
- `mode: edges`: a pixel is 1 where it sees the inner edge of a frame, a line `edge_px` pixels
  wide on either side of the opening's boundary.

Every pixel casts its ray and takes the nearest gate plane it meets within a frame (or an edge
band), so the near plane, the image border and occlusion (nearer gates over farther ones) come out
of the ray test itself. Two kernels per step:
1. `camera_gates` (per env and gate): the camera pose from the body pose, each gate's pose in the
   camera frame and the pixel box its frame can cover (culling the rest of the image);
2. `camera_render` (per env and block of rows): for each row, each gate's columns whose rays
   can meet its frame or edge band (the box, cut to the row's span of the outer rectangle, less
   the span that sees through the opening), the ray test; then noise and dropout. The frames form
   a ring: this step's goes into slot `frame_slot`, which the host advances before every step, and
   a new episode fills every slot with its first frame.
   `FrameHistory` orders the ring newest first for the actor, in the copy the observation needs
   anyway (moving the frames down in the kernel cost as much as drawing them).

Camera frame (as the body's: x forward, y left, z up), tilted up by `tilt_deg` about body y and
offset by `offset` in the body frame. Pixel (row, col): row 0 at the top, col 0 at the left; the
focal length f = (width / 2) / tan(fov / 2) in pixels, square pixels, the principal point at the
image centre. The ray of pixel centre (row + 0.5, col + 0.5) is
    d = (1, -(col + 0.5 - width / 2) / f, -(row + 0.5 - height / 2) / f)   (camera frame),
so a ray parameter t is the depth along the optical axis, and `near` clips in depth.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Literal

import torch
import warp as wp

from warpquad.buffers import fill, params_struct
from warpquad.gates import TrackTable, gate_position
from warpquad.math import quat_rotate_wxyz
from warpquad.schema import require

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@dataclass
class CameraConfig:
    """A body-fixed pinhole camera that sees the gates (the perception mode's actor input)."""

    enabled: bool = False
    """Render the camera every policy step; the actor then sees its frames, its last actions and
    (with `imu`) the IMU, and no state: position, attitude, velocity and gates go to the critic only."""
    width: int = 32
    """Image width (pixels)."""
    height: int = 24
    """Image height (pixels)."""
    fov_deg: float = 110.0
    """Horizontal field of view (deg); racing FPV lenses see 110-150 deg."""
    tilt_deg: float = 20.0
    """Up-tilt of the optical axis from body x (deg), as racers mount their cameras for fast flight."""
    offset: list[float] = field(default_factory=lambda: [0.02, 0.0, 0.01])
    """Camera position in the body frame (m)."""
    near: float = 0.05
    """Near clipping depth (m)."""
    mode: Literal["mask", "edges"] = "edges"
    """'edges': the inner edges of the openings, lines of constant width in pixels (Geles et al.'s
    abstraction); 'mask': the frames' border rings (thinner than a pixel beyond a few metres)."""
    edge_px: float = 0.75
    """'edges': half width of an edge line (pixels, at the image centre's scale)."""
    frames: int = 3
    """Frames the actor sees: this step's and the k - 1 before it (a new episode repeats its first)."""
    imu: bool = True
    """The actor also sees the IMU: gyro (with `randomize.rate_bias` and `obs_noise.rates`) and the
    accelerometer (with `obs_noise.acceleration`)."""
    last_action: bool = True
    """The actor also sees its previous action. Off for a distillation's student: fed the teacher's
    previous action, a student learns to copy it and cannot fly alone (BENCHMARKS.md, issue 24)."""

    def __post_init__(self) -> None:
        require(self.width >= 4 and self.height >= 4, "width/height", "must be >= 4 pixels")
        require(0.0 < self.fov_deg < 170.0, "fov_deg", "must be in (0, 170)")
        require(-90.0 < self.tilt_deg < 90.0, "tilt_deg", "must be in (-90, 90)")
        require(len(self.offset) == 3, "offset", "needs 3 values (m, body frame)")
        require(self.near > 0.0, "near", "must be > 0")
        require(self.edge_px > 0.0, "edge_px", "must be > 0")
        require(self.frames >= 1, "frames", "must be >= 1")
        require(self.imu or self.last_action, "imu", "the actor needs the IMU or its last action beside the frames")

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.fov_deg))


CameraParams = params_struct(
    "CameraParams",
    __name__,
    CameraConfig,
    doc="`camera:` by name, the focal length, and the randomisation of what the camera sees.",
    edges=bool,  # mode 'edges' (else 'mask')
    focal_px=float,
    tilt_rad=float,  # nominal up-tilt
    tilt_noise_rad=float,  # per-env tilt: nominal + uniform(+- this), drawn at each episode's first frame
    pixel_noise=float,  # std of Gaussian noise added to every pixel
    dropout=float,  # probability that a drawn pixel reads 0
    rows_per_thread=int,  # image rows one thread of `camera_render` draws
)


def camera_params(
    cfg: CameraConfig,
    tilt_noise_deg: float = 0.0,
    pixel_noise: float = 0.0,
    dropout: float = 0.0,
    rows_per_thread: int | None = None,
):
    """The kernel constants of a `camera:` section and its randomisation (`randomize.camera_*`);
    `rows_per_thread`: 1 on a GPU, None (the whole image) on the CPU."""
    return fill(
        CameraParams,
        cfg,
        edges=cfg.mode == "edges",
        tilt_rad=math.radians(cfg.tilt_deg),
        tilt_noise_rad=math.radians(tilt_noise_deg),
        pixel_noise=pixel_noise,
        dropout=dropout,
        rows_per_thread=rows_per_thread or cfg.height,
    )


@wp.struct
class CameraInputs:
    """What the camera reads of the env (one shard's views)."""

    qpos: wp.array2d(dtype=float)  # the body pose
    track: wp.array(dtype=int)  # each env's track this episode
    gate_offset: wp.array2d(dtype=wp.vec3)  # each env's gate displacement (read if gate_pos_noise > 0)
    episode_length: wp.array(dtype=int)  # 0: a new episode (its tilt is drawn, its first frame fills the ring)
    rng: wp.array(dtype=wp.uint32)  # the env's RNG state, which seeds the pixel noise (not advanced)


@wp.struct
class CameraBuffers:
    """Per-env camera state (one shard's views)."""

    camera_tilt: wp.array(dtype=float)  # the env's up-tilt this episode (rad)
    gate_rot: wp.array2d(dtype=wp.mat33)  # envs x max gates: camera frame -> gate frame
    gate_origin: wp.array2d(dtype=wp.vec3)  # the camera's position in each gate's frame (m)
    gate_box: wp.array2d(dtype=wp.vec4i)  # pixel box a gate can cover: row0, row1, col0, col1 (empty: row0 > row1)
    image: wp.array4d(dtype=float)  # envs x frames x height x width: a ring of frames (see `frame_slot`)
    frame_slot: wp.array(dtype=int)  # [slot]: where this step's frame goes (the host advances it; not per env)
    depth: wp.array3d(dtype=float)  # envs x height x width: depth of the newest frame's nearest hit (m; 1e9: none)


@wp.func
def camera_pose(worldid: int, p: CameraParams, tilt: float, qpos: wp.array2d(dtype=float)) -> tuple[wp.vec3, wp.mat33]:
    """World position of the camera and its rotation camera -> world (columns: its axes)."""
    pos = wp.vec3(qpos[worldid, 0], qpos[worldid, 1], qpos[worldid, 2])
    q = wp.vec4(qpos[worldid, 3], qpos[worldid, 4], qpos[worldid, 5], qpos[worldid, 6])  # w, x, y, z
    c = wp.cos(tilt)
    s = wp.sin(tilt)
    # Camera axes in the body frame: forward tilted up about body y, left = body y.
    fwd = quat_rotate_wxyz(q, wp.vec3(c, 0.0, s))
    left = quat_rotate_wxyz(q, wp.vec3(0.0, 1.0, 0.0))
    up = quat_rotate_wxyz(q, wp.vec3(-s, 0.0, c))
    return pos + quat_rotate_wxyz(q, p.offset), wp.matrix_from_cols(fwd, left, up)


@wp.func
def project(p: CameraParams, v: wp.vec3) -> wp.vec2:
    """Pixel coordinates (row, col) of a camera-frame point in front of the camera (v.x > 0)."""
    return wp.vec2(0.5 * float(p.height) - p.focal_px * v[2] / v[0], 0.5 * float(p.width) - p.focal_px * v[1] / v[0])


@wp.func
def outer_corner(centre: wp.vec3, gate_to_cam: wp.mat33, outer: wp.vec2, k: int) -> wp.vec3:
    """Camera-frame corner k (counter-clockwise from +y +z in gate coordinates) of the outer rectangle."""
    sy = wp.where(k == 0 or k == 3, 1.0, -1.0)
    sz = wp.where(k < 2, 1.0, -1.0)
    return centre + gate_to_cam @ wp.vec3(0.0, sy * outer[0], sz * outer[1])


@wp.func
def gate_pixel_box(p: CameraParams, centre: wp.vec3, cam_to_gate: wp.mat33, outer: wp.vec2) -> wp.vec4i:
    """Pixels the gate's outer rectangle (half sizes `outer`, centre in the camera frame) can
    cover: the box of its projection clipped at the near plane (the corners in front and the
    points where its sides cross the plane); empty when it lies behind."""
    gate_to_cam = wp.transpose(cam_to_gate)
    lo = wp.vec2(1.0e9, 1.0e9)
    hi = wp.vec2(-1.0e9, -1.0e9)
    front = int(0)  # noqa: UP018 (a variable the loop mutates)
    for k in range(4):
        a = outer_corner(centre, gate_to_cam, outer, k)
        b = outer_corner(centre, gate_to_cam, outer, (k + 1) % 4)
        if a[0] > p.near:
            front += 1
            px = project(p, a)
            lo = wp.min(lo, px)
            hi = wp.max(hi, px)
        if (a[0] > p.near) != (b[0] > p.near):  # this side crosses the near plane
            px = project(p, a + (p.near - a[0]) / (b[0] - a[0]) * (b - a))
            lo = wp.min(lo, px)
            hi = wp.max(hi, px)
    if front == 0:
        return wp.vec4i(1, 0, 1, 0)
    pad = 1.0 + p.edge_px  # pixel centres, edge bands beyond the opening
    return wp.vec4i(
        wp.max(int(wp.floor(wp.max(lo[0] - pad, -1.0))), 0),
        wp.min(int(wp.ceil(wp.min(hi[0] + pad, float(p.height)))), p.height - 1),
        wp.max(int(wp.floor(wp.max(lo[1] - pad, -1.0))), 0),
        wp.min(int(wp.ceil(wp.min(hi[1] + pad, float(p.width)))), p.width - 1),
    )


@wp.kernel
def camera_gates(
    # Model:
    p: CameraParams,
    gates: TrackTable,
    # Data in:
    env_in: CameraInputs,
    # Camera buffers (out: tilt at a new episode, gate_rot, gate_origin, gate_box):
    cb: CameraBuffers,
):
    """Per env and gate: the gate's pose in the camera frame and the pixel box it can cover (and at
    an episode's first step, its camera tilt: nominal, or drawn from a stream of the env's RNG
    state that leaves the state itself alone)."""
    worldid, gate = wp.tid()
    track = env_in.track[worldid]
    if gate >= gates.num_gates[track]:
        return
    tilt = cb.camera_tilt[worldid]
    if env_in.episode_length[worldid] == 0:  # a new episode: its camera tilt (every gate's thread alike)
        tilt = p.tilt_rad
        if p.tilt_noise_rad > 0.0:
            rng = wp.rand_init(int(env_in.rng[worldid]), p.width * p.height)  # past the pixels' streams
            tilt = tilt + p.tilt_noise_rad * (2.0 * wp.randf(rng) - 1.0)
        if gate == 0:
            cb.camera_tilt[worldid] = tilt
    cam_pos, cam_to_world = camera_pose(worldid, p, tilt, env_in.qpos)
    centre = gate_position(gates, env_in.gate_offset, worldid, track, gate)
    world_to_gate = gates.world_to_gate[track, gate]
    cam_to_gate = world_to_gate @ cam_to_world
    cb.gate_rot[worldid, gate] = cam_to_gate
    cb.gate_origin[worldid, gate] = world_to_gate @ (cam_pos - centre)
    outer = gates.half_size[track, gate] + wp.vec2(gates.border, gates.border)
    centre_cam = wp.transpose(cam_to_world) @ (centre - cam_pos)
    cb.gate_box[worldid, gate] = gate_pixel_box(p, centre_cam, cam_to_gate, outer)


@wp.func
def ray_value(
    near: float, edges: bool, edge_px: float, focal_px: float, half: wp.vec2, border: float, o: wp.vec3, d: wp.vec3
) -> wp.vec2:
    """(depth, value) where the ray o + t d (gate frame) meets the gate: value 1 on a drawn pixel,
    0 on the rest of the frame (it occludes in 'edges' mode); depth < 0 where it misses."""
    if d[0] == 0.0:
        return wp.vec2(-1.0, 0.0)
    t = -o[0] / d[0]
    if t <= near:
        return wp.vec2(-1.0, 0.0)
    ay = wp.abs(o[1] + t * d[1])
    az = wp.abs(o[2] + t * d[2])
    on_frame = ay <= half[0] + border and az <= half[1] + border and (ay > half[0] or az > half[1])
    if not edges:
        return wp.where(on_frame, wp.vec2(t, 1.0), wp.vec2(-1.0, 0.0))
    band = edge_px * t / focal_px  # edge_px pixels at depth t, in metres on the gate
    on_edge = wp.abs(wp.max(ay - half[0], az - half[1])) <= band
    if on_edge:
        return wp.vec2(t, 1.0)
    return wp.where(on_frame, wp.vec2(t, 0.0), wp.vec2(-1.0, 0.0))


@wp.func
def keep_side(a: float, b: float, span: wp.vec2) -> wp.vec2:
    """`span` (an interval of c) cut to where a + b c >= 0."""
    lo = span[0]
    hi = span[1]
    if b > 0.0:
        lo = wp.max(lo, -a / b)
    elif b < 0.0:
        hi = wp.min(hi, -a / b)
    elif a < 0.0:
        hi = lo - 1.0
    return wp.vec2(lo, hi)


@wp.func
def rect_span(
    o: wp.vec3, ray0: wp.vec3, step: wp.vec3, half: wp.vec2, near: float, lo: float, hi: float, unknown: wp.vec2
) -> wp.vec2:
    """The columns c in [lo, hi] whose ray ray0 + c step (gate frame, from o) meets the gate plane
    beyond `near` within |y| <= half[0], |z| <= half[1] (empty: [0] > [1]). With D(c) the ray's x,
    the hit's y is (o.y D - o.x ray.y) / D, so each bound is linear in c once D's sign is known;
    where D changes sign in [lo, hi] (the rays turn parallel to the plane), `unknown`."""
    d_lo = ray0[0] + lo * step[0]
    d_hi = ray0[0] + hi * step[0]
    if d_lo * d_hi <= 0.0:
        return unknown
    sg = wp.where(d_lo > 0.0, 1.0, -1.0)
    # Beyond the near plane: t = -o.x / D > near, i.e. -o.x sg - near sg D >= 0.
    span = keep_side(-o[0] * sg - near * sg * ray0[0], -near * sg * step[0], wp.vec2(lo, hi))
    for axis in range(2):
        a0 = o[axis + 1] * ray0[0] - o[0] * ray0[axis + 1]
        a1 = o[axis + 1] * step[0] - o[0] * step[axis + 1]
        h = half[axis]
        span = keep_side(h * sg * ray0[0] - a0, h * sg * step[0] - a1, span)  # y D sg <= h |D|
        span = keep_side(h * sg * ray0[0] + a0, h * sg * step[0] + a1, span)  # y D sg >= -h |D|
    return span


@wp.kernel
def camera_render(
    # Model:
    p: CameraParams,
    gates: TrackTable,
    # Data in:
    env_in: CameraInputs,
    # Camera buffers (in: gate_rot, gate_origin, gate_box; out: image, depth):
    cb: CameraBuffers,
):
    """Per env and block of image rows: this step's frame, into history slot `frame_slot`, drawn
    gate by gate over the columns of the gate's box, the nearest hit kept in `depth`. A thread
    draws `rows_per_thread` rows: one on a GPU, the whole image on the CPU, where starting a
    thread costs more than drawing a row."""
    worldid, block = wp.tid()
    track = env_in.track[worldid]
    w = p.width
    f = cb.frame_slot[0]
    for row in range(block * p.rows_per_thread, wp.min((block + 1) * p.rows_per_thread, p.height)):
        for col in range(w):
            cb.image[worldid, f, row, col] = 0.0
            cb.depth[worldid, row, col] = 1.0e9
        dz = -(float(row) + 0.5 - 0.5 * float(p.height)) / p.focal_px
        for g in range(gates.num_gates[track]):
            box = cb.gate_box[worldid, g]
            if row < box[0] or row > box[1]:
                continue
            m = cb.gate_rot[worldid, g]
            o = cb.gate_origin[worldid, g]
            half = gates.half_size[track, g]
            # The ray of column c in the gate frame: m @ (1, -(c + 0.5 - w/2) / f, dz) = ray0 + c step.
            step = m @ wp.vec3(0.0, -1.0 / p.focal_px, 0.0)
            ray0 = m @ wp.vec3(1.0, -(0.5 - 0.5 * float(w)) / p.focal_px, dz)
            c0 = box[2]
            c1 = box[3]
            # Only the columns whose ray meets the frame (or an edge band) need the test: the span of
            # the outer rectangle, minus the span that sees through the opening (k0..k1).
            grow = gates.border
            shrink = float(0.0)  # noqa: UP018
            if p.edges:  # the band is edge_px pixels at the hit's depth, which is monotone along a row
                t_max = wp.max(
                    wp.max(-o[0] / (ray0[0] + float(c0) * step[0]), -o[0] / (ray0[0] + float(c1) * step[0])), 0.0
                )
                shrink = p.edge_px * t_max / p.focal_px
                grow = wp.max(grow, shrink)
            whole = wp.vec2(float(c0), float(c1))  # test every column of the box
            outer = rect_span(o, ray0, step, half + wp.vec2(grow, grow), p.near, float(c0), float(c1), whole)
            c0 = wp.max(c0, int(wp.floor(outer[0])) - 1)
            c1 = wp.min(c1, int(wp.ceil(outer[1])) + 1)
            k0 = c1 + 1
            k1 = c1
            if half[0] > shrink and half[1] > shrink:
                opening = half - wp.vec2(shrink, shrink)
                inner = rect_span(o, ray0, step, opening, p.near, float(c0), float(c1), wp.vec2(1.0, 0.0))  # none
                k0 = int(wp.ceil(inner[0])) + 1
                k1 = int(wp.floor(inner[1])) - 1
            for col in range(c0, c1 + 1):
                if col >= k0 and col <= k1:
                    continue
                hit = ray_value(p.near, p.edges, p.edge_px, p.focal_px, half, gates.border, o, ray0 + float(col) * step)
                if hit[0] > 0.0 and hit[0] < cb.depth[worldid, row, col]:
                    cb.depth[worldid, row, col] = hit[0]
                    cb.image[worldid, f, row, col] = hit[1]
        if p.pixel_noise > 0.0 or p.dropout > 0.0:
            for col in range(w):
                # A per-pixel stream from the env's state of this step (the step kernel advances it).
                rng = wp.rand_init(int(env_in.rng[worldid]), row * w + col)
                value = cb.image[worldid, f, row, col]
                if value > 0.0 and wp.randf(rng) < p.dropout:
                    value = 0.0
                cb.image[worldid, f, row, col] = value + p.pixel_noise * wp.randn(rng)
        if env_in.episode_length[worldid] == 0:  # a new episode: its first frame fills the history
            for k in range(p.frames):
                if k != f:
                    for col in range(w):
                        cb.image[worldid, k, row, col] = cb.image[worldid, f, row, col]


def render(p: CameraParams, gates: TrackTable, env: CameraInputs, cb: CameraBuffers, max_gates: int) -> None:
    """Draw this step's frame of every env (of one shard's views) into `cb.image`."""
    n = env.qpos.shape[0]
    wp.launch(camera_gates, (n, max_gates), inputs=[p, gates, env], outputs=[cb])
    blocks = (p.height + p.rows_per_thread - 1) // p.rows_per_thread
    wp.launch(camera_render, (n, blocks), inputs=[p, gates, env], outputs=[cb])


class FrameHistory:
    """The host side of the frame ring: the slot of each step's frame, and the frames newest first.

    `advance()` before every render (a step or a reset) picks the next slot and writes it to the
    device (no sync). `ordered()` gathers the ring newest first into an output buffer that nothing
    else holds: a fresh tensor of this size costs 7x the copy on the CPU (its pages are faulted in
    anew every step), so the buffers are kept, and one is reused only once no tensor or view of it
    is left outside this pool (rsl-rl copies the observation into its storage after the next step)."""

    POOL = 4

    def __init__(self, frames: int, device: str) -> None:
        self.count = 0
        self.frames = frames
        self.slot = wp.zeros(1, dtype=int, device=device)
        self._slot_t = wp.to_torch(self.slot)
        dev = self._slot_t.device
        self._order = [torch.tensor([(s - k) % frames for k in range(frames)], device=dev) for s in range(frames)]
        self._pool: list[torch.Tensor] = []

    def advance(self) -> None:
        self.count += 1
        self._slot_t.fill_(self.count % self.frames)

    @property
    def order(self) -> torch.Tensor:
        """The ring's slots, newest frame first."""
        return self._order[self.count % self.frames]

    def ordered(self, image: torch.Tensor) -> torch.Tensor:
        """The ring (envs x frames x H x W), newest frame first, in a buffer of its own."""
        out = self._free_buffer(image)
        torch.index_select(image, 1, self.order, out=out)
        return out

    def _free_buffer(self, like: torch.Tensor) -> torch.Tensor:
        for i in range(len(self._pool)):
            # Held by the pool's list alone (and this call's argument): no tensor object outside,
            # and its storage is used by no view.
            if sys.getrefcount(self._pool[i]) == 2 and _storage_users(self._pool[i]) == 1:
                return self._pool[i]
        out = torch.empty_like(like)
        if len(self._pool) < self.POOL:
            self._pool.append(out)
        return out


def _storage_users(t: torch.Tensor) -> int:
    """Tensors sharing `t`'s memory (views included)."""
    return torch._C._storage_Use_Count(t.untyped_storage()._cdata) - 1  # minus the temporary storage object
