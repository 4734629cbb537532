"""mujoco-warp vs MuJoCo C on the vehicle's MJCF, and the conventions the kernels rely on."""

from __future__ import annotations

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from tests.reference import wrench_from_motors
from warpquad.schema import ASSET_DIR
from warpquad.sim import Simulator


def test_trajectories_match_mujoco_c(cf2):
    """Random motor commands held for 0.05 s each, 1 s of flight, 8 worlds: same path as mj_step."""
    rng = np.random.default_rng(1)
    n, steps, hold = 8, 200, 10
    sim = Simulator(cf2.mjm, n, "cpu", physics_dt=0.005)
    mjm = sim.mjm
    datas = [mujoco.MjData(mjm) for _ in range(n)]
    qpos0 = np.tile([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
    qpos0[:, :3] += rng.uniform(-0.5, 0.5, (n, 3))
    for i, d in enumerate(datas):
        d.qpos[:] = qpos0[i]
    sim.qpos[:] = wp.to_torch(wp.array(qpos0.astype(np.float32), device="cpu"))
    sim.qvel.zero_()
    xfrc_t = wp.to_torch(sim.data.xfrc_applied)
    cmd = np.zeros((n, 4))
    max_err = 0.0
    for t in range(steps):
        if t % hold == 0:
            # Around hover, with enough spread to tumble the body within the second.
            hover = cf2.mass * cf2.gravity / (4 * cf2.max_thrust)
            cmd = np.clip(hover + rng.normal(0, 0.08, (n, 4)), 0, 1)
        qpos_w = sim.qpos.numpy().astype(np.float64)
        for i, d in enumerate(datas):
            d.xfrc_applied[cf2.body_id] = wrench_from_motors(cf2, d.qpos, cmd[i])
            xfrc_t[i, cf2.body_id] = wp.to_torch(
                wp.array(wrench_from_motors(cf2, qpos_w[i], cmd[i]).astype(np.float32))
            )
            mujoco.mj_step(mjm, d)
        sim.step()
        ref = np.stack([d.qpos for d in datas])
        max_err = max(max_err, np.abs(sim.qpos.numpy() - ref).max())
    ref_vel = np.stack([d.qvel for d in datas])
    moved = np.abs(ref[:, :3] - qpos0[:, :3]).max()
    assert moved > 0.1, "the test must exercise real motion"
    assert np.abs(ref_vel[:, 3:]).max() > 1.0, "and real rotation"
    # float32 (Warp) vs float64 (C) over 200 steps of free flight.
    assert max_err < 2e-3, max_err
    np.testing.assert_allclose(sim.qvel.numpy(), ref_vel, atol=2e-2)


def test_free_joint_conventions(cf2):
    """xfrc_applied is (force, torque) in the world frame at the COM; qvel[3:6] is body-frame."""
    mjm = cf2.mjm
    d = mujoco.MjData(mjm)
    # Body yawed 90 degrees: a world-x torque is a body-(-y) torque.
    d.qpos[:] = [0, 0, 1, np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    mjm.opt.gravity[:] = 0
    try:
        m = mjw.put_model(mjm)
        dw = mjw.put_data(mjm, d, nworld=1, nconmax=0, njmax=0)
        xf = np.zeros((1, mjm.nbody, 6), dtype=np.float32)
        xf[0, cf2.body_id] = [1e-3, 0, 0, 1e-6, 0, 0]
        dw.xfrc_applied = wp.array(xf, dtype=wp.spatial_vector, device="cpu")
        mjw.step(m, dw)
        qvel = dw.qvel.numpy()[0]
    finally:
        mjm.opt.gravity[:] = [0, 0, -9.81]
    assert qvel[0] > 0 and abs(qvel[1]) < 1e-9  # linear velocity: world frame
    assert qvel[4] < 0 and abs(qvel[3]) < 1e-6 * abs(qvel[4])  # angular: body frame


def test_eulerdamp_trap_is_pinned():
    """mujoco-warp 4.0: with njmax=0 and eulerdamp on, mjw.step leaves the state unchanged.

    The assets disable eulerdamp; this test shows why and fails if the assets lose the flag.
    """
    xml = (ASSET_DIR / "cf2.xml").read_text()
    assert 'eulerdamp="disable"' in xml

    def fall(xml_text: str) -> float:
        mjm = mujoco.MjModel.from_xml_string(xml_text)
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=2, nconmax=0, njmax=0)
        for _ in range(20):
            mjw.step(m, d)
        return 1.0 - float(d.qpos.numpy()[0, 2])

    assert fall(xml) > 1e-3  # disabled: falls under gravity
    stuck = fall(xml.replace(' eulerdamp="disable"', ""))
    # If a mujoco-warp release fixes the trap this goes non-zero; then the flag is merely harmless.
    assert stuck < 1e-6, "mujoco-warp no longer freezes with eulerdamp on: the workaround can be revisited"


@wp.kernel
def _count_up(counter_io: wp.array(dtype=int)):
    counter_io[wp.tid()] += 1


def test_replay_keeps_the_captured_buffers_alive(cf2):
    """A graph holds raw pointers only: what its launches use must live as long as its replay.
    (A benchmark's state arrays, freed under a CUDA graph, were an illegal memory access.)"""
    import gc
    import weakref

    sim = Simulator(cf2.mjm, 4, "cpu", physics_dt=0.005)

    def make_replay():
        counter = wp.zeros(4, dtype=int, device="cpu")
        replay = sim.capture(lambda s: wp.launch(_count_up, 4, outputs=[counter], device="cpu"))
        return replay, weakref.ref(counter)

    replay, counter_ref = make_replay()
    gc.collect()
    assert counter_ref() is not None, "the captured array was freed while its graph can still replay"
    replay()
    replay()
    np.testing.assert_array_equal(counter_ref().numpy(), [3, 3, 3, 3])  # the warm-up run + 2 replays
