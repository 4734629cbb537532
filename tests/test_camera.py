"""The FPV gate camera against a NumPy pinhole projection of the gates' corners on hand-made poses.

The kernels cast one ray per pixel; the reference projects each gate's outer and inner corners
into the image and classifies the pixel centres by point-in-quad, drawing far gates first (a
painter's algorithm), so the two share no code.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
import warp as wp

from warpquad.camera import CameraBuffers, CameraConfig, CameraInputs, GateLines, camera_params, render
from warpquad.gates import track_table
from warpquad.tracks import Gate, Track

FAR_AWAY = Gate(position=[-50.0, 0.0, 0.0], size=[1.0, 1.0])  # behind the camera: a track needs 2 gates


def quat_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion w, x, y, z (columns: the rotated frame's axes)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quat(m: np.ndarray) -> np.ndarray:
    """w, x, y, z of a rotation matrix (w > 0 branch; the test rotations are far from 180 deg)."""
    w = 0.5 * math.sqrt(1.0 + np.trace(m))
    return np.array([w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)])


def kernel_images(cfg: CameraConfig, gates: list[Gate], border: float, qpos: np.ndarray, **kwargs) -> np.ndarray:
    """The newest frame the kernels draw for each env at its pose qpos[i] (x, y, z, w, x, y, z)."""
    gates = gates if len(gates) >= 2 else [*gates, FAR_AWAY]
    table = track_table(Track(gates=gates), border, 0.0)
    n, n_gates = len(qpos), len(gates)
    cb = CameraBuffers()
    cb.camera_tilt = wp.zeros(n, dtype=float)
    cb.gate_rays = wp.zeros((n, n_gates), dtype=wp.mat33)
    cb.gate_origin = wp.zeros((n, n_gates), dtype=wp.vec3)
    cb.gate_box = wp.zeros((n, n_gates), dtype=wp.vec4i)
    cb.gate_lines = wp.zeros((n, n_gates), dtype=GateLines)
    cb.image = wp.zeros((n, cfg.frames, cfg.height, cfg.width), dtype=float)
    cb.depth = wp.zeros((n, cfg.height, cfg.width), dtype=float)
    cb.frame_slot = wp.zeros(1, dtype=int)
    env = CameraInputs()
    env.qpos = wp.array(np.asarray(qpos, dtype=np.float32), dtype=float)
    env.track = wp.zeros(n, dtype=int)
    env.gate_offset = wp.zeros((n, n_gates), dtype=wp.vec3)
    env.episode_length = wp.zeros(n, dtype=int)
    env.rng = wp.array(12345 + np.arange(n), dtype=wp.uint32)
    render(camera_params(cfg, **kwargs), table, env, cb, n_gates)
    return cb.image.numpy()[:, 0]


def kernel_image(cfg: CameraConfig, gates: list[Gate], border: float, pos, quat, **kwargs) -> np.ndarray:
    """The newest frame the kernels draw for one env at (pos, quat)."""
    return kernel_images(cfg, gates, border, np.array([[*pos, *quat]]), **kwargs)[0]


def camera_frame(cfg: CameraConfig, pos, quat) -> tuple[np.ndarray, np.ndarray]:
    r_wb = quat_matrix(quat)
    t = math.radians(cfg.tilt_deg)
    r_bc = np.array([[math.cos(t), 0.0, -math.sin(t)], [0.0, 1.0, 0.0], [math.sin(t), 0.0, math.cos(t)]])
    return np.asarray(pos) + r_wb @ np.asarray(cfg.offset), r_wb @ r_bc


def _inside(quad: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Pixel centres inside a convex quad of (row, col) corners."""
    sign = []
    for k in range(4):
        (r0, c0), (r1, c1) = quad[k], quad[(k + 1) % 4]
        sign.append((r1 - r0) * (cols - c0) - (c1 - c0) * (rows - r0))
    sign = np.stack(sign)
    return (sign > 0).all(0) | (sign < 0).all(0)


def reference_image(cfg: CameraConfig, gates: list[Gate], border: float, pos, quat) -> np.ndarray:
    """The pinhole projection of every gate in front of the camera, painted far to near."""
    f = 0.5 * cfg.width / math.tan(math.radians(0.5 * cfg.fov_deg))
    cam, r_wc = camera_frame(cfg, pos, quat)
    rows, cols = np.meshgrid(np.arange(cfg.height) + 0.5, np.arange(cfg.width) + 0.5, indexing="ij")
    img = np.zeros((cfg.height, cfg.width))

    def project(points: np.ndarray) -> np.ndarray:
        v = (points - cam) @ r_wc  # camera frame
        assert (v[:, 0] > cfg.near).all(), "the reference needs the whole gate in front of the camera"
        return np.stack([0.5 * cfg.height - f * v[:, 2] / v[:, 0], 0.5 * cfg.width - f * v[:, 1] / v[:, 0]], -1)

    def corners(g: Gate, grow: float) -> np.ndarray:
        hw, hh = 0.5 * g.size[0] + grow, 0.5 * g.size[1] + grow
        local = np.array([[0, hw, hh], [0, -hw, hh], [0, -hw, -hh], [0, hw, -hh]], dtype=np.float64)
        return np.asarray(g.position) + local @ quat_matrix(g.quat).T

    front = [g for g in gates if (np.asarray(g.position) - cam) @ r_wc[:, 0] > 0]
    for g in sorted(front, key=lambda g: -np.linalg.norm(np.asarray(g.position) - cam)):
        ring = _inside(project(corners(g, border)), rows, cols) & ~_inside(project(corners(g, 0.0)), rows, cols)
        img[ring] = 1.0
    return img


def reference_edges(cfg: CameraConfig, gates: list[Gate], border: float, depth_of) -> np.ndarray:
    """'edges' images of gates facing the camera (centred on its axis, no tilt): each gate's band
    of +- edge_px pixels around its projected opening, its ring an occluder, far to near."""
    f = 0.5 * cfg.width / math.tan(math.radians(0.5 * cfg.fov_deg))
    rows, cols = np.meshgrid(np.arange(cfg.height) + 0.5, np.arange(cfg.width) + 0.5, indexing="ij")
    dr, dc = np.abs(rows - 0.5 * cfg.height), np.abs(cols - 0.5 * cfg.width)
    img = np.zeros((cfg.height, cfg.width))
    for g in sorted(gates, key=lambda g: -depth_of(g)):
        a, b = 0.5 * g.size[0] * f / depth_of(g), 0.5 * g.size[1] * f / depth_of(g)
        ab, bb = a + border * f / depth_of(g), b + border * f / depth_of(g)
        edge = np.abs(np.maximum(dc - a, dr - b)) <= cfg.edge_px
        ring = (dc <= ab) & (dr <= bb) & ~((dc <= a) & (dr <= b))
        occ = edge | ring
        img[occ] = edge[occ]
    return img


LEVEL = [1.0, 0.0, 0.0, 0.0]
FLAT = CameraConfig(width=64, height=48, fov_deg=90.0, tilt_deg=0.0, offset=[0.0, 0.0, 0.0], mode="mask")  # f = 32 px


def test_a_gate_centred_ahead_is_a_centred_square_of_the_expected_size():
    gate = Gate(position=[2.1, 0.0, 0.0], size=[1.0, 1.0])
    img = kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL)
    np.testing.assert_array_equal(img, reference_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL))
    # Outer half size 0.6 m * 32 / 2.1 m = 9.14 px, inner 7.62 px: pixel centres at 0.5 ... 8.5 from
    # the image centre are on the ring from 8.5 out, so an 18 x 18 square with a 16 x 16 hole.
    rows, cols = np.nonzero(img)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (24 - 9, 24 + 8, 32 - 9, 32 + 8)
    assert img.sum() == 18 * 18 - 16 * 16
    np.testing.assert_array_equal(img, img[::-1]) and np.testing.assert_array_equal(img, img[:, ::-1])


def test_a_gate_behind_the_camera_gives_nothing():
    gates = [Gate(position=[-2.1, 0.0, 0.0], size=[1.0, 1.0]), Gate(position=[-0.02, 0.0, 0.0], size=[1.0, 1.0])]
    assert not kernel_image(FLAT, gates, 0.1, [0.0, 0.0, 0.0], LEVEL).any()


def test_a_gate_half_out_of_view_is_clipped_at_the_border():
    # The left image border looks along y = x (90 deg fov): a gate centred there is cut in half.
    gate = Gate(position=[2.1, 2.1, 0.13], size=[1.0, 1.0])
    img = kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL)
    ref = reference_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL)
    assert np.count_nonzero(img != ref) <= 2  # pixel centres on a projected edge may round either way
    assert img[:, 0].any() and not img[:, FLAT.width // 2 :].any()
    assert 0 < img.sum() < 0.75 * (18 * 18 - 16 * 16)


def test_the_near_plane_clips():
    cfg = CameraConfig(width=32, height=24, fov_deg=90.0, tilt_deg=0.0, offset=[0.0, 0.0, 0.0], near=0.3, mode="mask")
    facing = {d: Gate(position=[d, 0.0, 0.0], size=[0.3, 0.3]) for d in (0.25, 0.35)}
    assert not kernel_image(cfg, [facing[0.25]], 0.1, [0.0, 0.0, 0.0], LEVEL).any()
    assert kernel_image(cfg, [facing[0.35]], 0.1, [0.0, 0.0, 0.0], LEVEL).any()
    # Turned 80 deg about z, the frame runs from behind the camera to 0.74 m deep: each pixel whose
    # ray meets the frame is drawn exactly when it meets it beyond the near plane.
    q = [math.cos(math.radians(40)), 0.0, 0.0, math.sin(math.radians(40))]
    gate = Gate(position=[0.3, 0.0, 0.0], quat=q, size=[0.5, 0.5])
    img = kernel_image(cfg, [gate], 0.2, [0.0, 0.0, 0.0], LEVEL)
    f = 0.5 * cfg.width / math.tan(math.radians(0.5 * cfg.fov_deg))
    rows, cols = np.meshgrid(np.arange(cfg.height) + 0.5, np.arange(cfg.width) + 0.5, indexing="ij")
    rays = np.stack([np.ones_like(rows), -(cols - 0.5 * cfg.width) / f, -(rows - 0.5 * cfg.height) / f], -1)
    r = quat_matrix(q)
    t = (np.asarray(gate.position) @ r[:, 0]) / (rays @ r[:, 0])  # depth of the plane along each ray
    local = (t[..., None] * rays - np.asarray(gate.position)) @ r
    ay, az = np.abs(local[..., 1]), np.abs(local[..., 2])
    ring = (ay <= 0.45) & (az <= 0.45) & ((ay > 0.25) | (az > 0.25))
    assert (ring & (t > 0) & (t <= cfg.near)).any() and (ring & (t > cfg.near)).any()
    np.testing.assert_array_equal(img, (ring & (t > cfg.near)).astype(float))


def test_of_two_gates_the_nearer_is_drawn_over_the_farther():
    cfg = CameraConfig(width=64, height=48, fov_deg=90.0, tilt_deg=0.0, offset=[0.0, 0.0, 0.0], mode="edges")
    near = Gate(position=[2.1, 0.0, 0.0], size=[0.6, 0.6])  # opening edge 4.6 px out, its ring to 9.1 px
    far = Gate(position=[4.1, 0.0, 0.0], size=[1.6, 1.6])  # opening edge 6.2 px out: behind the near ring
    origin = [0.0, 0.0, 0.0]
    both = kernel_image(cfg, [far, near], 0.3, origin, LEVEL)
    np.testing.assert_array_equal(both, kernel_image(cfg, [near, far], 0.3, origin, LEVEL))  # depth, not order
    alone = {k: kernel_image(cfg, [g], 0.3, origin, LEVEL) for k, g in (("near", near), ("far", far))}

    def depth(g: Gate) -> float:
        return g.position[0]

    np.testing.assert_array_equal(both, reference_edges(cfg, [far, near], 0.3, depth))
    np.testing.assert_array_equal(alone["far"], reference_edges(cfg, [far], 0.3, depth))
    np.testing.assert_array_equal(both, alone["near"])  # the far gate's edges are hidden
    assert (alone["far"] > both).any()
    # Seen through a larger near opening, the far gate shows again.
    wide = Gate(position=[2.1, 0.0, 0.0], size=[1.6, 1.6])
    through = kernel_image(cfg, [wide, far], 0.3, origin, LEVEL)
    np.testing.assert_array_equal(through, reference_edges(cfg, [far, wide], 0.3, depth))
    assert (through * alone["far"]).sum() > 0


def _random_rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(-max_angle, max_angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def _scene(rng: np.random.Generator) -> tuple[list[Gate], np.ndarray, np.ndarray]:
    """A drone with a tilted, offset camera and three gates ahead of it in random poses."""
    pos = rng.uniform(-1, 1, 3)
    r_wb = _random_rotation(rng, 0.5)
    gates = []
    for depth in (2.3, 3.7, 5.9):
        centre = pos + r_wb @ np.array([depth, rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.6)])
        r = r_wb @ _random_rotation(rng, 0.6)
        gates.append(Gate(position=list(centre), quat=list(matrix_quat(r)), size=list(rng.uniform(0.6, 1.4, 2))))
    return gates, pos, matrix_quat(r_wb)


CAM = CameraConfig(width=48, height=36, fov_deg=100.0, tilt_deg=25.0, offset=[0.05, 0.01, 0.02], mode="mask")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_poses_match_the_projection(seed):
    gates, pos, quat = _scene(np.random.default_rng(seed))
    img = kernel_image(CAM, gates, 0.15, pos, quat)
    ref = reference_image(CAM, gates, 0.15, pos, quat)
    assert ref.sum() > 20
    assert np.count_nonzero(img != ref) <= 3  # pixel centres within float32 rounding of an edge


def brute_force(cfg: CameraConfig, gates: list[Gate], border: float, pos, quat) -> np.ndarray:
    """Every pixel's ray against every gate plane in float64, no culling: the nearest frame hit
    (mask) or the nearest frame-or-band hit, drawn where it is within the band (edges)."""
    f = 0.5 * cfg.width / math.tan(math.radians(0.5 * cfg.fov_deg))
    cam, r_wc = camera_frame(cfg, pos, quat)
    rows, cols = np.meshgrid(np.arange(cfg.height) + 0.5, np.arange(cfg.width) + 0.5, indexing="ij")
    rays = np.stack([np.ones_like(rows), -(cols - 0.5 * cfg.width) / f, -(rows - 0.5 * cfg.height) / f], -1) @ r_wc.T
    depth, img = np.full(rows.shape, np.inf), np.zeros(rows.shape)
    for g in gates:
        r = quat_matrix(g.quat)
        o = (cam - np.asarray(g.position)) @ r  # the camera in the gate frame
        d = rays @ r
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[0] / d[..., 0]
        ay, az = np.abs(o[1] + t * d[..., 1]), np.abs(o[2] + t * d[..., 2])
        hw, hh = 0.5 * g.size[0], 0.5 * g.size[1]
        frame = (ay <= hw + border) & (az <= hh + border) & ((ay > hw) | (az > hh))
        edge = (
            np.abs(np.maximum(ay - hw, az - hh)) <= cfg.edge_px * t / f if cfg.mode == "edges" else np.zeros_like(frame)
        )
        hit = (frame | edge) & (t > cfg.near) & (t < depth)
        depth[hit], img[hit] = t[hit], edge[hit] | (frame[hit] & (cfg.mode == "mask"))
    return img


@pytest.mark.parametrize("mode", ["mask", "edges"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_culling_keeps_every_pixel_of_a_brute_force_ray_test(mode, seed):
    """The pixel boxes and row spans skip only pixels no gate covers, close gates included."""
    rng = np.random.default_rng(10 + seed)
    gates, pos, quat = _scene(rng)
    # One more gate close by and turned, so that it crosses the near plane or the image border.
    cam, r_wc = camera_frame(CAM, pos, quat)
    r = r_wc @ _random_rotation(rng, 1.2)
    close = cam + r_wc @ np.array([0.3, rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)])
    gates.append(Gate(position=list(close), quat=list(matrix_quat(r)), size=[0.5, 0.5]))
    cfg = dataclasses.replace(CAM, mode=mode, near=0.1)
    img = kernel_image(cfg, gates, 0.15, pos, quat)
    ref = brute_force(cfg, gates, 0.15, pos, quat)
    assert ref.sum() > 20
    assert np.count_nonzero(img != ref) <= 4  # pixel centres within float32 rounding of an edge
    # A thread per row (the GPU's launch) draws the same image as a thread per image (the CPU's).
    np.testing.assert_array_equal(img, kernel_image(cfg, gates, 0.15, pos, quat, rows_per_thread=1))


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation, w, x, y, z."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@pytest.mark.parametrize("mode", ["mask", "edges"])
def test_culling_changes_no_pixel_in_a_thousand_random_views(mode):
    """The row spans are exact: the render equals the one that ray-tests every pixel of every gate's
    box, pixel for pixel, over random views among random gates (close ones, gates across the near
    plane or behind the camera, edge-on ones), in both launch layouts."""
    rng = np.random.default_rng(7)
    gates = [
        Gate(
            position=list(rng.uniform([-5, -5, 0], [5, 5, 3])),
            quat=list(_random_quat(rng)),
            size=list(rng.uniform(0.4, 1.5, 2)),
        )
        for _ in range(6)
    ]
    n = 1000
    near_gate = np.array([gates[k].position for k in rng.integers(0, 6, n)]) + rng.normal(0, 0.6, (n, 3))
    pos = np.where(rng.random((n, 1)) < 0.5, near_gate, rng.uniform([-6, -6, 0], [6, 6, 3], (n, 3)))
    quat = np.array([_random_quat(rng) for _ in range(n)])
    qpos = np.concatenate([pos, quat], 1)
    cfg = dataclasses.replace(CAM, mode=mode)
    img = kernel_images(cfg, gates, 0.15, qpos)
    assert img.sum() > 20 * n  # most views see gates
    np.testing.assert_array_equal(img, kernel_images(cfg, gates, 0.15, qpos, cull=False))
    np.testing.assert_array_equal(img, kernel_images(cfg, gates, 0.15, qpos, rows_per_thread=1))


@pytest.mark.parametrize("seed", [0, 1])
def test_the_image_depends_only_on_the_pose_relative_to_the_gates(seed):
    rng = np.random.default_rng(seed)
    gates, pos, quat = _scene(rng)
    img = kernel_image(CAM, gates, 0.15, pos, quat)
    # Move and turn the whole scene (drone and gates) rigidly: the same picture.
    r, shift = _random_rotation(rng, math.pi), rng.uniform(-20, 20, 3)
    moved = [
        Gate(position=list(r @ g.position + shift), quat=list(matrix_quat(r @ quat_matrix(g.quat))), size=g.size)
        for g in gates
    ]
    img_moved = kernel_image(CAM, moved, 0.15, r @ pos + shift, matrix_quat(r @ quat_matrix(quat)))
    assert img.sum() > 20
    assert np.count_nonzero(img != img_moved) <= 3
    # Moving the drone alone changes it.
    assert not np.array_equal(img, kernel_image(CAM, gates, 0.15, pos + np.array([0.0, 0.2, 0.0]), quat))


def test_dropout_and_noise_are_seeded_per_pixel():
    gate = Gate(position=[2.1, 0.0, 0.0], size=[1.0, 1.0])
    clean = kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL)
    dropped = kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL, dropout=0.5)
    assert ((dropped == 1) <= (clean == 1)).all()
    assert 0.3 < dropped.sum() / clean.sum() < 0.7
    noisy = kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL, pixel_noise=0.1)
    assert 0.07 < np.std(noisy - clean) < 0.13
    np.testing.assert_array_equal(noisy, kernel_image(FLAT, [gate], 0.1, [0.0, 0.0, 0.0], LEVEL, pixel_noise=0.1))


# ----------------------------------------------------------------------------------------------
# The camera in the race env: observation groups, frame history, config, training


def _camera_env(n: int = 8, *overrides: str):
    from warpquad.tasks import env_from_config, load_task_config

    cfg = load_task_config("race_circle_camera", [f"num_envs={n}", *overrides])
    return env_from_config(cfg, "cpu")


def test_the_actor_sees_frames_imu_and_last_action_and_no_state():
    from warpquad.observation import columns
    from warpquad.tasks.race.config import RACE_SLOTS
    from warpquad.tasks.race.types import RaceObsColumns

    env = _camera_env(8)
    cc = env.cfg.camera
    obs, *_ = env.step(torch.rand(8, 4) * 2 - 1)
    assert obs["camera"].shape == (8, cc.frames, cc.height, cc.width)
    assert obs["critic"].shape == (8, env.num_obs)
    assert [s.name for s in env.cfg.actor_slots()] == ["rate", "acc", "last_action"]
    cols = columns(RaceObsColumns, RACE_SLOTS, env.cfg.race)
    expect = torch.cat(
        [obs["critic"][:, c : c + w] for c, w in ((cols.rate, 3), (cols.acc, 3), (cols.last_action, 4))], 1
    )
    assert torch.equal(obs["policy"], expect)
    assert obs["camera"].any()  # random starts face a gate
    # The frames are what the camera kernels draw from each env's pose (env 0's newest).
    np.testing.assert_array_equal(obs["camera"][0].numpy(), env.camera_frames(0))


def test_the_actor_can_go_without_its_last_action() -> None:
    from warpquad.errors import ConfigError
    from warpquad.observation import columns
    from warpquad.tasks import load_task_config
    from warpquad.tasks.race.config import RACE_SLOTS
    from warpquad.tasks.race.types import RaceObsColumns

    env = _camera_env(4, "camera.last_action=false")
    obs, *_ = env.step(torch.rand(4, 4) * 2 - 1)
    assert [s.name for s in env.cfg.actor_slots()] == ["rate", "acc"]
    cols = columns(RaceObsColumns, RACE_SLOTS, env.cfg.race)
    expect = torch.cat([obs["critic"][:, cols.rate : cols.rate + 3], obs["critic"][:, cols.acc : cols.acc + 3]], 1)
    assert torch.equal(obs["policy"], expect)
    with pytest.raises(ConfigError, match="camera.imu"):
        load_task_config("race_circle_camera", ["camera.last_action=false", "camera.imu=false"])


def test_the_frames_are_newest_first_and_a_new_episode_repeats_its_first():
    env = _camera_env(8, "race.start_gate=random")
    obs, _ = env.reset()
    first = obs["camera"].clone()
    assert all(torch.equal(first[:, k], first[:, 0]) for k in range(env.cfg.camera.frames))
    history = [first[:, 0]]
    for _ in range(6):
        obs, _, done, _ = env.step(torch.full((8, 4), 0.3))
        assert not done.any()
        history.insert(0, obs["camera"][:, 0].clone())
        for k in range(env.cfg.camera.frames):
            assert torch.equal(obs["camera"][:, k], history[min(k, len(history) - 1)])
    assert not torch.equal(history[0], history[-1])  # the drones moved
    # An observation handed out is never overwritten by later steps (the output buffers are pooled).
    keep = obs["camera"]
    snapshot = keep.clone()
    for _ in range(6):
        env.step(torch.full((8, 4), 0.3))
    assert torch.equal(keep, snapshot)


def test_camera_config_errors_name_the_key():
    from warpquad.errors import ConfigError
    from warpquad.tasks import load_task_config

    with pytest.raises(ConfigError, match="race.obs_last_action"):
        load_task_config("race_circle_camera", ["race.obs_last_action=false"])
    with pytest.raises(ConfigError, match="race.obs_acceleration"):
        load_task_config("race_circle_camera", ["race.obs_acceleration=false"])
    load_task_config("race_circle_camera", ["race.obs_acceleration=false", "camera.imu=false"])
    with pytest.raises(ConfigError, match="policy.cnn"):
        load_task_config(
            "hover", ["policy.cnn.output_channels=[8]", "policy.cnn.kernel_size=[3]", "policy.cnn.stride=[1]"]
        )
    with pytest.raises(ConfigError, match="camera.fov_deg"):
        load_task_config("race_circle_camera", ["camera.fov_deg=180"])


def test_ppo_trains_a_cnn_actor_beside_an_mlp_critic(tmp_path):
    from rsl_rl.models import CNNModel, MLPModel

    from warpquad.tasks import load_task_config
    from warpquad.training import Trainer

    # Two world shards, as a CPU run of the task's size has: the frame copy runs in their threads,
    # outside the rollout's inference mode.
    sets = ["num_envs=16", "runner.num_steps_per_env=8", "sim.cpu_threads=2", "sim.min_worlds_per_thread=8"]
    cfg = load_task_config("race_circle_camera", sets)
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    assert tr.env.num_shards == 2
    assert isinstance(tr.alg.actor, CNNModel) and type(tr.alg.critic) is MLPModel
    before = [p.detach().clone() for p in tr.alg.actor.cnns.parameters()]
    tr.learn(2)
    assert any(not torch.equal(a, b) for a, b in zip(before, tr.alg.actor.cnns.parameters(), strict=True))
    tr.env.get_observations()  # outside inference mode, after frames written inside it


def test_frames_in_channels_last_memory_change_no_value(tmp_path):
    """On the CPU the stored frames and the convolutions are channels-last (each pixel's frames
    side by side): the same shapes, the same stored values as the env's observation, and the
    actor's output equal to the contiguous layout's."""
    from warpquad.tasks import load_task_config
    from warpquad.training import Trainer

    cfg = load_task_config("race_circle_camera", ["num_envs=16", "runner.num_steps_per_env=4"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    first = tr.env.get_observations()["camera"].clone()
    tr.collect()
    stored = tr.alg.storage.observations
    frames = stored["camera"]
    assert frames.shape == (4, 16, cfg.camera.frames, cfg.camera.height, cfg.camera.width)
    assert frames.flatten(0, 1).is_contiguous(memory_format=torch.channels_last)
    assert torch.equal(frames[0], first) and first.abs().sum() > 0  # the rollout's first frames
    batch = stored.flatten(0, 1)[torch.randperm(64)[:32]]
    assert batch["camera"].is_contiguous(memory_format=torch.channels_last)  # the minibatch gather keeps it
    with torch.no_grad():
        fast = tr.alg.actor(batch)
        for cnn in tr.alg.actor.cnns.values():
            cnn.to(memory_format=torch.contiguous_format)
        plain = tr.alg.actor(batch.apply(lambda t: t.contiguous()))
    torch.testing.assert_close(fast, plain, rtol=1e-5, atol=1e-6)
