"""An FPV gate camera in Warp kernels: what a body-fixed pinhole camera sees of the gates' frames.

The image is the one of "Demonstrating Agile Flight from Pixels without State Estimation" (Geles et
al., RSS 2024): the gates alone, as binary pixels, which a few kernels draw without a renderer.
- `mode: mask`: a pixel is 1 where it sees a gate's frame (the border ring around the opening);
- `mode: edges`: a pixel is 1 where it sees the inner edge of a frame, a line `edge_px` pixels
  wide on either side of the opening's boundary.

Every pixel casts its ray and takes the nearest gate plane it meets within a frame (or an edge
band), so the near plane, the image border and occlusion (nearer gates over farther ones) come out
of the ray test itself. Two kernels per step:
1. `camera_gates` (per env and gate on a GPU, per env on the CPU): the camera pose from the body
   pose; for each gate its pose in the camera frame, the pixel box its frame can cover, and its
   frame region and its opening as half-planes over the pixels (`region_lines`: the edge band is
   edge_px pixels at the hit's depth, which makes both linear in the pixel, so they are exact);
2. `camera_render` (per env and block of rows): gate by gate, on each row of its box, the ray test
   on the columns of its frame region less those of its opening; then noise and dropout. The
   frames form a ring: this step's goes into slot `frame_slot`, which the host advances before
   every step, and a new episode fills every slot with its first frame.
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
from collections.abc import Callable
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
    band_per_m=float,  # 'edges': an edge band's half width on the gate per metre of depth (edge_px / f); 'mask': 0
    tilt_rad=float,  # nominal up-tilt
    tilt_noise_rad=float,  # per-env tilt: nominal + uniform(+- this), drawn at each episode's first frame
    pixel_noise=float,  # std of Gaussian noise added to every pixel
    dropout=float,  # probability that a drawn pixel reads 0
    rows_per_thread=int,  # image rows one thread of `camera_render` draws
    cull=bool,  # test only the columns of a gate's frame region (off: its whole box; for the tests)
)


def camera_params(
    cfg: CameraConfig,
    tilt_noise_deg: float = 0.0,
    pixel_noise: float = 0.0,
    dropout: float = 0.0,
    rows_per_thread: int | None = None,
    cull: bool = True,
):
    """The kernel constants of a `camera:` section and its randomisation (`randomize.camera_*`);
    `rows_per_thread`: 1 on a GPU, None (the whole image) on the CPU; `cull=False` ray-tests every
    pixel of a gate's box (the reference the culling is tested against)."""
    return fill(
        CameraParams,
        cfg,
        edges=cfg.mode == "edges",
        band_per_m=cfg.edge_px / cfg.focal_px if cfg.mode == "edges" else 0.0,
        tilt_rad=math.radians(cfg.tilt_deg),
        tilt_noise_rad=math.radians(tilt_noise_deg),
        pixel_noise=pixel_noise,
        dropout=dropout,
        rows_per_thread=rows_per_thread or cfg.height,
        cull=cull,
    )


NUM_LINES = 10
"""Half-planes per gate over the pixels (`region_lines`): rays toward its plane, hits beyond `near`,
the four sides of its frame's outer rectangle grown by the edge band, and the four sides of its
opening shrunk by it."""
GateLines = wp.types.matrix(shape=(NUM_LINES, 4), dtype=float)
"""A gate's half-planes, one per row (see `row_line`)."""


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
    gate_rays: wp.array2d(dtype=wp.mat33)  # envs x max gates: pixel rays in the gate frame (see `gate_view`)
    gate_origin: wp.array2d(dtype=wp.vec3)  # the camera's position in each gate's frame (m)
    gate_box: wp.array2d(dtype=wp.vec4i)  # pixel box a gate can cover: row0, row1, col0, col1 (empty: row0 > row1)
    gate_lines: wp.array2d(dtype=GateLines)  # envs x max gates: the half-planes of `region_lines`
    image: wp.array4d(dtype=float)  # envs x frames x height x width: a ring of frames (see `frame_slot`)
    frame_slot: wp.array(dtype=int)  # [slot]: where this step's frame goes (the host advances it; not per env)
    # Scratch, the nearest hit per pixel of the frame being drawn (m; 1e9: none): envs x height x width
    # on a GPU; on the CPU, where one thread draws a shard's envs one after another, 1 x height x width
    # per shard, which stays in cache.
    depth: wp.array3d(dtype=float)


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
    box = wp.vec4i(
        wp.max(int(wp.floor(wp.max(lo[0] - pad, -1.0))), 0),
        wp.min(int(wp.ceil(wp.min(hi[0] + pad, float(p.height)))), p.height - 1),
        wp.max(int(wp.floor(wp.max(lo[1] - pad, -1.0))), 0),
        wp.min(int(wp.ceil(wp.min(hi[1] + pad, float(p.width)))), p.width - 1),
    )
    if box[0] > box[1] or box[2] > box[3]:  # beside the image
        return wp.vec4i(1, 0, 1, 0)
    return box


@wp.func
def row_line(a: wp.vec3) -> wp.vec4:
    """The half-plane a[0] + a[1] c + a[2] r >= 0 over pixel (column c, row r), stored as
    (a[0], a[2], a[1], 1 / a[1]) so that a row's bound on c costs no division."""
    return wp.vec4(a[0], a[2], a[1], wp.where(a[1] != 0.0, 1.0 / a[1], 0.0))


@wp.func
def region_lines(
    o: wp.vec3,
    rays: wp.mat33,
    near: float,
    outer: wp.vec2,
    opening: wp.vec2,
    band: float,
    worldid: int,
    gate: int,
    lines: wp.array2d(dtype=GateLines),
):
    """The gate's NUM_LINES half-planes into lines[worldid, gate], by row: 0-1, the rays that reach its
    plane beyond `near`; 2-5, hits (y, z) with |y| <= outer[0] + band t and |z| <= outer[1] + band t
    (t: the hit's depth); 6-9, |y| <= opening[0] - band t and |z| <= opening[1] - band t.
    With the ray's gate-frame components D, Y, Z linear in (c, r) (the rows of `rays`) and sg the
    sign a ray needs to reach the plane (sg D > 0), the hit is y = (o.y D - o.x Y) / D at
    t = |o.x| / (sg D), so |y| <= h + band t reads |o.y D - o.x Y| <= h sg D + band |o.x|: linear
    in (c, r), as the others are."""
    dd = wp.vec3(rays[0, 0], rays[0, 1], rays[0, 2])
    toward = wp.where(o[0] < 0.0, 1.0, -1.0) * dd
    ny = o[1] * dd - o[0] * wp.vec3(rays[1, 0], rays[1, 1], rays[1, 2])
    nz = o[2] * dd - o[0] * wp.vec3(rays[2, 0], rays[2, 1], rays[2, 2])
    widen = wp.vec3(band * wp.abs(o[0]), 0.0, 0.0)
    m = GateLines()
    m[0] = row_line(toward)
    m[1] = row_line(wp.vec3(wp.abs(o[0]), 0.0, 0.0) - near * toward)  # t > near
    for k in range(2):
        h = wp.where(k == 0, outer, opening)
        w = wp.where(k == 0, widen, -widen)
        m[2 + 4 * k] = row_line(h[0] * toward - ny + w)
        m[3 + 4 * k] = row_line(h[0] * toward + ny + w)
        m[4 + 4 * k] = row_line(h[1] * toward - nz + w)
        m[5 + 4 * k] = row_line(h[1] * toward + nz + w)
    lines[worldid, gate] = m


@wp.func
def gate_view(
    p: CameraParams,
    gates: TrackTable,
    env_in: CameraInputs,
    cb: CameraBuffers,
    worldid: int,
    track: int,
    gate: int,
    cam_pos: wp.vec3,
    cam_to_world: wp.mat33,
):
    """One gate's pose in the camera frame, the pixel box it can cover, and two regions of it as
    half-planes over the pixels:
    - the pixels that can see its frame or an edge band: its outer rectangle grown by the band;
    - those that see through its opening clear of the band: the opening shrunk by the band."""
    centre = gate_position(gates, env_in.gate_offset, worldid, track, gate)
    world_to_gate = gates.world_to_gate[track, gate]
    cam_to_gate = world_to_gate @ cam_to_world
    half = gates.half_size[track, gate]
    outer = half + wp.vec2(gates.border, gates.border)
    box = gate_pixel_box(p, wp.transpose(cam_to_world) @ (centre - cam_pos), cam_to_gate, outer)
    cb.gate_box[worldid, gate] = box
    if box[0] > box[1]:  # out of view: the render reads nothing else of this gate
        return
    o = world_to_gate @ (cam_pos - centre)
    # The ray of pixel (r, c), camera frame (1, -(c + 0.5 - w/2) / f, -(r + 0.5 - h/2) / f), in the
    # gate frame: column 0 + c column 1 + r column 2.
    inv_f = 1.0 / p.focal_px
    rays = wp.matrix_from_cols(
        cam_to_gate @ wp.vec3(1.0, (0.5 * float(p.width) - 0.5) * inv_f, (0.5 * float(p.height) - 0.5) * inv_f),
        cam_to_gate @ wp.vec3(0.0, -inv_f, 0.0),
        cam_to_gate @ wp.vec3(0.0, 0.0, -inv_f),
    )
    cb.gate_rays[worldid, gate] = rays
    cb.gate_origin[worldid, gate] = o
    region_lines(o, rays, p.near, outer, half, p.band_per_m, worldid, gate, cb.gate_lines)


@wp.kernel
def camera_gates(
    # Model:
    p: CameraParams,
    gates: TrackTable,
    gates_per_thread: int,
    # Data in:
    env_in: CameraInputs,
    # Camera buffers (out: tilt at a new episode, gate_rays, gate_origin, gate_box, gate_lines):
    cb: CameraBuffers,
):
    """Per env and block of gates: the camera pose (at an episode's first step, its camera tilt:
    nominal, or drawn from a stream of the env's RNG state that leaves the state itself alone),
    then `gate_view` of each gate. A thread takes one gate on a GPU and all of an env's on the
    CPU, which then computes the camera pose once."""
    worldid, block = wp.tid()
    track = env_in.track[worldid]
    gate = block * gates_per_thread
    end = wp.min(gate + gates_per_thread, gates.num_gates[track])
    if gate >= end:
        return
    tilt = cb.camera_tilt[worldid]
    if env_in.episode_length[worldid] == 0:  # a new episode: its camera tilt (every thread of the env alike)
        tilt = p.tilt_rad
        if p.tilt_noise_rad > 0.0:
            rng = wp.rand_init(int(env_in.rng[worldid]), p.width * p.height)  # past the pixels' streams
            tilt = tilt + p.tilt_noise_rad * (2.0 * wp.randf(rng) - 1.0)
        if block == 0:
            cb.camera_tilt[worldid] = tilt
    cam_pos, cam_to_world = camera_pose(worldid, p, tilt, env_in.qpos)
    while gate < end:
        gate_view(p, gates, env_in, cb, worldid, track, gate, cam_pos, cam_to_world)
        gate += 1


@wp.func
def ray_value(near: float, edges: bool, band: float, half: wp.vec2, border: float, o: wp.vec3, d: wp.vec3) -> wp.vec2:
    """(depth, value) where the ray o + t d (gate frame) meets the gate: value 1 on a drawn pixel,
    0 on the rest of the frame (it occludes in 'edges' mode); depth < 0 where it misses. An edge
    band is `band` t metres wide on the gate: edge_px pixels at depth t."""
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
    on_edge = wp.abs(wp.max(ay - half[0], az - half[1])) <= band * t
    if on_edge:
        return wp.vec2(t, 1.0)
    return wp.where(on_frame, wp.vec2(t, 0.0), wp.vec2(-1.0, 0.0))


SPAN_MARGIN = wp.constant(0.05)
"""Columns of margin on either side of a span's bounds, for their rounding (a pixel's centre sits on
an integer column)."""
CULL_MIN_COLUMNS = wp.constant(3)
"""Rows of fewer columns of a gate are tested whole: cutting them costs more than it saves."""


@wp.func
def cut(line: wp.vec4, row: float, span: wp.vec2) -> wp.vec2:
    """`span` (columns of this row) cut to the half-plane `line` (see `row_line`); empty: [0] > [1].
    Selects, not branches: which bound a line sets changes from line to line (12% of the render)."""
    a = line[0] + line[1] * row
    x = -a * line[3]
    lo = wp.where(line[2] > 0.0, wp.max(span[0], x), span[0])
    hi = wp.where(line[2] < 0.0, wp.min(span[1], x), span[1])
    return wp.vec2(lo, wp.where(line[2] == 0.0 and a < 0.0, lo - 1.0, hi))


@wp.func
def row_columns(lines: GateLines, box: wp.vec4i, row: int, cull: bool) -> wp.vec4i:
    """The columns c0..c1 of a gate's box on this row whose rays can meet its frame or an edge band,
    and those of them, k0..k1, that see through its opening clear of the band (none: k0 > c1).
    Rows of a few columns are tested whole: cutting them costs more than it saves."""
    fr = float(row)
    c0 = box[2]
    c1 = box[3]
    if c1 - c0 < CULL_MIN_COLUMNS or not cull:
        return wp.vec4i(c0, c1, c1 + 1, c1)
    span = wp.vec2(float(c0), float(c1))
    for k in range(6):  # toward the plane, beyond `near`, the outer rectangle's sides
        span = cut(lines[k], fr, span)
    c0 = wp.max(c0, int(wp.ceil(span[0] - SPAN_MARGIN)))
    c1 = wp.min(c1, int(wp.floor(span[1] + SPAN_MARGIN)))
    if c1 - c0 < CULL_MIN_COLUMNS:
        return wp.vec4i(c0, c1, c1 + 1, c1)
    inner = wp.vec2(float(c0), float(c1))
    for k in range(6, NUM_LINES):  # the opening's sides
        inner = cut(lines[k], fr, inner)
    k0 = int(wp.ceil(inner[0] + SPAN_MARGIN))
    k1 = int(wp.floor(inner[1] - SPAN_MARGIN))
    if k0 > k1:
        return wp.vec4i(c0, c1, c1 + 1, c1)
    return wp.vec4i(c0, c1, k0, k1)


@wp.kernel
def camera_render(
    # Model:
    p: CameraParams,
    gates: TrackTable,
    # Data in:
    env_in: CameraInputs,
    # Camera buffers (in: gate_rays, gate_origin, gate_box, gate_lines; out: image, depth):
    cb: CameraBuffers,
):
    """Per env and block of image rows: this step's frame, into history slot `frame_slot`, drawn
    gate by gate over the rows of its box, the nearest hit kept in `depth`. On each row the ray
    test runs only on the columns of the gate's frame region less those of its opening
    (`region_lines`). A thread draws `rows_per_thread` rows: one on a GPU, the whole image on the
    CPU, where starting a thread costs more than drawing a row."""
    worldid, block = wp.tid()
    track = env_in.track[worldid]
    w = p.width
    f = cb.frame_slot[0]
    first = block * p.rows_per_thread
    last = wp.min(first + p.rows_per_thread, p.height) - 1
    d = wp.where(cb.depth.shape[0] == 1, 0, worldid)  # the depth scratch's image
    # The loops are `while` loops: on the CPU, Warp's iterator of a `range` with bounds known only
    # at run time costs about three times a pixel's clearing (BENCHMARKS.md, issue 24).
    row = first
    while row <= last:
        col = int(0)  # noqa: UP018
        while col < w:
            cb.image[worldid, f, row, col] = 0.0
            cb.depth[d, row, col] = 1.0e9
            col += 1
        row += 1
    g = int(0)  # noqa: UP018 (a variable the loop mutates)
    while g < gates.num_gates[track]:
        box = cb.gate_box[worldid, g]
        rays = cb.gate_rays[worldid, g]
        o = cb.gate_origin[worldid, g]
        half = gates.half_size[track, g]
        step = wp.vec3(rays[0, 1], rays[1, 1], rays[2, 1])  # per column
        down = wp.vec3(rays[0, 2], rays[1, 2], rays[2, 2])  # per row
        lines = cb.gate_lines[worldid, g]
        row = wp.max(box[0], first)
        while row <= wp.min(box[1], last):
            cols = row_columns(lines, box, row, p.cull)
            ray0 = wp.vec3(rays[0, 0], rays[1, 0], rays[2, 0]) + float(row) * down
            col = cols[0]
            while col <= cols[1]:
                if col == cols[2]:  # jump over the opening
                    col = cols[3] + 1
                if col <= cols[1]:
                    hit = ray_value(p.near, p.edges, p.band_per_m, half, gates.border, o, ray0 + float(col) * step)
                    if hit[0] > 0.0 and hit[0] < cb.depth[d, row, col]:
                        cb.depth[d, row, col] = hit[0]
                        cb.image[worldid, f, row, col] = hit[1]
                col += 1
            row += 1
        g += 1
    if p.pixel_noise > 0.0 or p.dropout > 0.0:
        row = first
        while row <= last:
            col = int(0)  # noqa: UP018
            while col < w:
                # A per-pixel stream from the env's state of this step (the step kernel advances it).
                rng = wp.rand_init(int(env_in.rng[worldid]), row * w + col)
                value = cb.image[worldid, f, row, col]
                if value > 0.0 and wp.randf(rng) < p.dropout:
                    value = 0.0
                cb.image[worldid, f, row, col] = value + p.pixel_noise * wp.randn(rng)
                col += 1
            row += 1
    if env_in.episode_length[worldid] == 0:  # a new episode: its first frame fills the history
        for k in range(p.frames):
            if k != f:
                row = first
                while row <= last:
                    col = int(0)  # noqa: UP018
                    while col < w:
                        cb.image[worldid, k, row, col] = cb.image[worldid, f, row, col]
                        col += 1
                    row += 1


def render(p: CameraParams, gates: TrackTable, env: CameraInputs, cb: CameraBuffers, max_gates: int) -> None:
    """Draw this step's frame of every env (of one shard's views) into `cb.image`."""
    n = env.qpos.shape[0]
    per = 1 if p.rows_per_thread == 1 else max_gates  # a thread per gate on a GPU, per env on the CPU
    wp.launch(camera_gates, (n, (max_gates + per - 1) // per), inputs=[p, gates, per, env], outputs=[cb])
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

    def ordered(
        self, image: torch.Tensor, each: Callable[[Callable[[int, int], None]], None] | None = None
    ) -> torch.Tensor:
        """The ring (envs x frames x H x W), newest frame first, in a buffer of its own; `each(fn)`
        runs fn(lo, hi) over blocks of envs in parallel threads (the copy is bound by memory, which
        one thread does not saturate)."""
        out = self._free_buffer(image)
        order = self.order

        def copy(lo: int, hi: int) -> None:
            torch.index_select(image[lo:hi], 1, order, out=out[lo:hi])

        if each is None:
            copy(0, image.shape[0])
        else:
            each(copy)
        return out

    def _free_buffer(self, like: torch.Tensor) -> torch.Tensor:
        for i in range(len(self._pool)):
            # Held by the pool's list alone (and this call's argument): no tensor object outside,
            # and its storage is used by no view.
            if sys.getrefcount(self._pool[i]) == 2 and _storage_users(self._pool[i]) == 1:
                return self._pool[i]
        # A normal tensor, not an inference tensor: the copy runs in the shards' threads, which are
        # outside torch.inference_mode (it is per thread), and get_observations() may run outside it.
        with torch.inference_mode(False):
            out = torch.empty_like(like)
        if len(self._pool) < self.POOL:
            self._pool.append(out)
        return out


def _storage_users(t: torch.Tensor) -> int:
    """Tensors sharing `t`'s memory (views included)."""
    return torch._C._storage_Use_Count(t.untyped_storage()._cdata) - 1  # minus the temporary storage object
