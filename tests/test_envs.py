# SPDX-License-Identifier: Apache-2.0
"""Gymnasium environments (envs/sphere_envs): registration, check_env, the vector-env contract, seeding,
autoreset, a forced divergence in one world, rgb_array rendering and Rerun rollouts, the training example."""

import importlib.metadata
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import rerun.chunk as rrc
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import check_obs
from gymnasium.vector import AutoresetMode

import sphere_envs
from sphere_envs.env import SPHereEnv, SPHereVectorEnv
from sphere_envs.recording import RecordRerun
from sphere_envs.render import BACKGROUND

TASKS = ["ClothCatch", "ClothTransport", "Pour"]
DEVICE = "cpu"
ROOT = Path(__file__).resolve().parents[1]


def test_registration_and_fresh_make():
    for name in TASKS:
        assert f"SPHere/{name}-v0" in gym.registry
    eps = importlib.metadata.distribution("sphere-newton").entry_points
    assert not [e for e in eps if e.group == "gymnasium.envs"]  # Gymnasium 1.x loads no such group
    # a fresh interpreter makes an env without `import sphere_envs` (the startup hook registered the ids,
    # tests/test_envs_registration.py)
    code = ("import gymnasium as gym; e = gym.make('SPHere/Pour-v0', device='cpu'); "
            "o, _ = e.reset(seed=0); print(o.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "(11,)" in out.stdout


@pytest.mark.parametrize("task", TASKS)
def test_check_env(task):
    with warnings.catch_warnings():
        # check_env and gym.make's passive checker warn about unbounded Box spaces, constant components
        # (low == high), observations outside the space, ...: none of that here
        warnings.simplefilter("error")
        env = gym.make(f"SPHere/{task}-v0", obs_mode="state+points", device=DEVICE, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=3)
        env.step(env.action_space.sample())
    space = env.observation_space["state"]
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))  # bounded by the task's geometry
    t = env.unwrapped.task
    raw = t.state_obs(t.measure())[0]  # unclipped: inside the bounds by construction
    assert np.all(raw >= space.low - 1e-6) and np.all(raw <= space.high + 1e-6), (raw, space)
    obs, info = env.reset(seed=3)
    assert set(obs) == {"state", "points"}
    assert obs["state"].shape == (env.unwrapped.task.state_dim,) and obs["points"].shape == (64, 3)
    for key in ("fraction_in_target", "spilled", "diverged", "fluid_iterations"):
        assert key in info
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(r)
    assert not info["diverged"]
    img = env.render()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    assert np.any(np.any(img != np.asarray(BACKGROUND, np.uint8), axis=-1))  # something drawn
    env.close()


def test_spec_time_limit_is_the_env_limit():
    """The spec's max_episode_steps is the env's own limit: gym.make's TimeLimit and the env truncate at the same
    step, once; make_vec hands the limit to the vector env (which has no TimeLimit wrapper)."""
    for name in TASKS:
        spec = gym.spec(f"SPHere/{name}-v0")
        assert spec.max_episode_steps == sphere_envs.TASKS[name].max_steps
    env = gym.make("SPHere/Pour-v0", device=DEVICE)
    assert env.spec.max_episode_steps == env.unwrapped.task.max_steps == 60
    assert [w for w in _wrappers(env) if isinstance(w, gym.wrappers.TimeLimit)]
    # the interplay at a short limit: the env (3 steps) and a TimeLimit of 3 end the episode together; a longer
    # TimeLimit never fires first; a shorter one ends it early (the env then wants a reset, as after its own)
    zero = np.zeros(3, np.float32)
    base = SPHereEnv("Pour", device=DEVICE, max_episode_steps=3)
    for wrapper, end in ((3, 3), (5, 3), (2, 2)):
        env = gym.wrappers.TimeLimit(base, wrapper)
        env.reset(seed=0)
        flags = [env.step(zero)[3] for _ in range(end)]
        assert flags == [False] * (end - 1) + [True], (wrapper, flags)
        env.reset(seed=0)
        assert env.step(zero)[3] is False  # the counters restart together
    venv = gym.make_vec("SPHere/Pour-v0", num_envs=1, vectorization_mode="vector_entry_point", device=DEVICE)
    assert venv.unwrapped.task.max_steps == 60
    with pytest.raises(ValueError, match="max_episode_steps"):
        SPHereVectorEnv("Pour", num_envs=1, device=DEVICE, max_episode_steps=0)


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


def test_observations_on_the_device():
    """obs_backend="warp" / "torch": the same observations as arrays on the env's device (torch via
    wp.to_torch, sharing the Warp array's memory)."""
    import warp as wp

    ref = SPHereVectorEnv("ClothCatch", num_envs=2, obs_mode="state+points", device=DEVICE)
    dev = SPHereVectorEnv("ClothCatch", num_envs=2, obs_mode="state+points", device=DEVICE, obs_backend="warp")
    a = np.random.default_rng(0).uniform(-1, 1, (2, 12)).astype(np.float32)
    for o_ref, o in ((ref.reset(seed=4)[0], dev.reset(seed=4)[0]), (ref.step(a)[0], dev.step(a)[0])):
        assert isinstance(o["state"], wp.array) and o["points"].device == wp.get_device(DEVICE)
        assert o["points"].shape == (2, 64, 3)
        np.testing.assert_array_equal(o["state"].numpy(), o_ref["state"])
        np.testing.assert_array_equal(o["points"].numpy(), o_ref["points"])
    torch = pytest.importorskip("torch")
    dev.obs_backend = "torch"  # the same env (points still gathered on the device), now as torch tensors
    o, o_ref = dev.reset(seed=4)[0], ref.reset(seed=4)[0]
    assert isinstance(o["points"], torch.Tensor) and o["points"].shape == (2, 64, 3)
    assert o["state"].device.type == "cpu" and o["state"].dtype == torch.float32
    np.testing.assert_array_equal(o["state"].numpy(), o_ref["state"])
    np.testing.assert_array_equal(o["points"].numpy(), o_ref["points"])
    with pytest.raises(ValueError, match="obs_backend"):
        SPHereVectorEnv("Pour", num_envs=1, device=DEVICE, obs_backend="jax")


def _run(env, actions):
    out = [env.reset(seed=11)[0]]
    for a in actions:
        out.append(env.step(a)[0])
    return np.stack(out)


def test_vector_env_contract_seeding_and_single_equivalence():
    n = 3
    venv = gym.make_vec("SPHere/Pour-v0", num_envs=n, vectorization_mode="vector_entry_point", device=DEVICE)
    assert isinstance(venv.unwrapped, SPHereVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == n
    assert venv.observation_space.shape == (n, 11) and venv.action_space.shape == (n, 3)
    obs, info = venv.reset(seed=11)
    assert venv.observation_space.contains(obs)
    for w in range(n):
        check_obs(obs[w], venv.single_observation_space, "reset")
    assert info["fraction_in_target"].shape == (n,) and info["_fraction_in_target"].all()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4, n, 3)).astype(np.float32)
    obs_a = _run(venv, actions)
    o, r, term, trunc, info = venv.step(actions[0])
    assert r.shape == (n,) and r.dtype == np.float64
    assert term.shape == trunc.shape == (n,) and term.dtype == trunc.dtype == np.bool_
    assert venv.observation_space.contains(o)
    # the same seed and actions: the same observations (CPU); different seeds: different randomizations
    obs_b = _run(venv, actions)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert len({round(float(x), 6) for x in obs_a[0, :, 0]}) == n  # each world its own cup start
    # world 1 of the batch is the single env seeded 12 (world i gets seed + i): the same start; after a step
    # the fluid agrees only within the pressure solver's tolerance (its stopping test is over all worlds at
    # once), and so does the cup, which the fluid pushes (two-way coupled): 4e-5 rad of tilt after one step
    env = SPHereEnv("Pour", device=DEVICE)
    single = [env.reset(seed=12)[0]] + [env.step(a[1])[0] for a in actions[:1]]
    np.testing.assert_array_equal(obs_a[0, 1], single[0])
    np.testing.assert_allclose(obs_a[1, 1], single[1], atol=2e-4)
    venv.close()


def test_vector_env_points_and_render():
    venv = SPHereVectorEnv("ClothCatch", num_envs=2, obs_mode="state+points", render_mode="rgb_array",
                           device=DEVICE)
    obs, _ = venv.reset(seed=1)
    assert venv.observation_space.contains(obs)
    assert obs["state"].shape == (2, 18) and obs["points"].shape == (2, 64, 3)
    for _ in range(3):
        obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs)
    assert np.all(info["emitted"] > 0) and np.all(info["fraction_in_target"] >= 0)
    lo = np.asarray(venv.task.domain[0], np.float32)
    active = ~np.all(obs["points"] == lo, axis=-1)
    assert active.any() and not active.all()  # some of the cloud emitted, some still waiting in the nozzle
    images = venv.render()
    assert len(images) == 2 and all(im.shape == (240, 320, 3) for im in images)
    venv.close()


def test_autoreset_next_step_and_partial_reset():
    n = 2
    venv = SPHereVectorEnv("Pour", num_envs=n, device=DEVICE)
    venv.task.max_steps = 3
    obs0, _ = venv.reset(seed=5)
    zero = np.zeros((n, 3), np.float32)
    for _ in range(2):
        obs, r, term, trunc, _ = venv.step(zero)
        assert not (term | trunc).any()
    obs, r, term, trunc, info = venv.step(zero)
    assert trunc.all() and not term.any()
    assert np.allclose(obs[:, -1], 1.0)  # time fraction of the episode's last observation
    obs, r, term, trunc, info = venv.step(np.ones((n, 3), np.float32))  # ignored: the worlds reset
    assert np.all(r == 0.0) and not (term | trunc).any()
    assert np.allclose(obs[:, -1], 0.0) and np.allclose(info["sim_time"], 0.0)
    np.testing.assert_allclose(obs[:, 1], obs0[:, 1])  # cup height back at the start
    # options={"reset_mask"}: only world 0 restarts
    venv.step(np.ones((n, 3), np.float32))
    obs, _ = venv.reset(options={"reset_mask": [True, False]})
    t = venv.task.sim.time()
    assert t[0] == 0.0 and t[1] > 0.0
    venv.close()


def test_vector_env_matches_gymnasium_sync_vector_env():
    """Gymnasium's own SyncVectorEnv over single envs is the reference for the VectorEnv contract (NEXT_STEP
    autoreset, seeding, spaces, info layout): the batched env must behave the same."""
    n, steps = 2, 8

    def make():
        env = SPHereEnv("Pour", device=DEVICE)
        env.task.max_steps = 3
        return env

    ref = gym.vector.SyncVectorEnv([make for _ in range(n)])
    venv = SPHereVectorEnv("Pour", num_envs=n, device=DEVICE)
    venv.task.max_steps = 3
    assert ref.metadata["autoreset_mode"] == venv.metadata["autoreset_mode"]
    assert ref.observation_space == venv.observation_space and ref.action_space == venv.action_space
    o_ref, i_ref = ref.reset(seed=21)
    o, i = venv.reset(seed=21)
    np.testing.assert_array_equal(o, o_ref)
    assert set(i_ref) <= set(i)
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    for a in actions:
        o_ref, r_ref, t_ref, tr_ref, i_ref = ref.step(a)
        o, r, t, tr, i = venv.step(a)
        np.testing.assert_array_equal(t, t_ref)
        np.testing.assert_array_equal(tr, tr_ref)
        # cup pose: the same commands; the water pushes the cup, and the water agrees within the pressure
        # solver's tolerance (its stopping test is over all worlds of a model), so the pose does too
        np.testing.assert_allclose(o[:, :4], o_ref[:, :4], atol=2e-3)
        np.testing.assert_array_equal(o[:, -1], o_ref[:, -1])  # episode time
        np.testing.assert_allclose(o, o_ref, atol=0.05)  # fluid fractions: to a particle or two
        np.testing.assert_allclose(r, r_ref, atol=0.05)
        for key in ("fraction_in_target", "spilled", "diverged"):
            np.testing.assert_allclose(i[key], i_ref[key], atol=0.05)
    ref.close()
    venv.close()


def test_forced_divergence_resets_one_world_only():
    n = 3
    venv = SPHereVectorEnv("Pour", num_envs=n, device=DEVICE)
    ref = SPHereVectorEnv("Pour", num_envs=n, device=DEVICE)
    a = np.tile(np.array([[0.5, 0.5, 0.3]], np.float32), (n, 1))
    start, _ = venv.reset(seed=7)
    ref.reset(seed=7)
    for _ in range(2):
        venv.step(a)
        ref.step(a)
    sim = venv.task.sim
    before, _ = venv.task.fluid_positions()
    q = sim.state.particle_q.numpy()
    q[sim.particles_per_world * 1 + int(sim.fluid_local[5])] = np.nan  # world 1 blows up
    sim.state.particle_q.assign(q)
    obs, r, term, trunc, info = venv.step(a)
    obs_ref, *_ = ref.step(a)
    fluid, _ = venv.task.fluid_positions()
    fluid_ref, _ = ref.task.fluid_positions()
    assert info["diverged"].tolist() == [False, True, False]
    assert "fluid solver" in info["divergence_cause"][1] and info["divergence_cause"][0] == ""
    assert trunc.tolist() == [False, True, False] and r[1] == 0.0
    np.testing.assert_allclose(obs[1], start[1], atol=1e-6)  # world 1 is back at its start
    # the others went on: the same step as without the blow-up (to the pressure solver's tolerance, the cup
    # too: the water pushes it)
    np.testing.assert_allclose(obs[[0, 2], :4], obs_ref[[0, 2], :4], atol=2e-3)
    np.testing.assert_allclose(fluid[[0, 2]], fluid_ref[[0, 2]], atol=2e-3)
    assert np.abs(fluid[[0, 2]] - before[[0, 2]]).max() > 1e-3  # ... and did move
    assert sim.divergences.tolist() == [0, 1, 0]
    for _ in range(2):
        obs, r, term, trunc, info = venv.step(a)
        assert np.all(np.isfinite(obs)) and not info["diverged"].any()
    # a finite blow-up: one particle of world 2 at 40 m/s, beyond the solver's speed limit (the speed of sound)
    assert sim.fluid.speed_of_sound < 40.0
    qd = sim.state.particle_qd.numpy()
    qd[sim.particles_per_world * 2 + int(sim.fluid_local[7])] = (0.0, 0.0, -40.0)
    sim.state.particle_qd.assign(qd)
    obs, r, term, trunc, info = venv.step(a)
    assert info["diverged"].tolist() == [False, False, True], info["divergence_cause"]
    assert "speed" in info["divergence_cause"][2]
    assert sim.divergences.tolist() == [0, 1, 1]
    venv.close()
    ref.close()


def _rows(summary: str, entity: str) -> int:
    lines = [line for line in summary.splitlines() if line.startswith(f"{entity} ")]
    assert lines, f"{entity} not in the recording"
    assert all("'step'" in line and "'sim_time'" in line for line in lines), lines
    return sum(int(re.search(r"rows=(\d+)", line).group(1)) for line in lines)


@pytest.mark.parametrize("task", TASKS)
def test_random_rollout_records_rrd(task, tmp_path):
    path = tmp_path / f"{task}.rrd"
    env = RecordRerun(gym.make(f"SPHere/{task}-v0", device=DEVICE), path)
    env.reset(seed=0)
    env.action_space.seed(0)
    steps = 4
    for _ in range(steps):
        env.step(env.action_space.sample())
    env.close()
    summary = rrc.RrdReader(path).store().summary()
    assert _rows(summary, "/world/fluid") == steps + 1
    assert _rows(summary, "/reward") == steps
    assert _rows(summary, "/action/0") == steps
    assert _rows(summary, "/info/fraction_in_target") == steps
    if task == "Pour":
        assert _rows(summary, "/world/body") == steps + 1
        assert "/world/body/cup_bottom" in summary
    else:
        assert _rows(summary, "/world/cloth") == steps + 1


def test_training_example_runs():
    sys.path.insert(0, str(ROOT / "envs" / "examples"))
    try:
        import train_cem
    finally:
        sys.path.pop(0)
    history = train_cem.main(["--task", "Pour", "--worlds", "2", "--iterations", "2", "--horizon", "3"])
    assert len(history) == 2 and all(np.isfinite(history))


def test_pour_cup_carries_its_water_and_pours_it():
    """Pour's cup is a MuJoCo body on position actuators, two-way coupled: at rest it sags below its commanded
    height by the weight of cup and water over the actuator stiffness (the water's weight reaches it only
    through the fluid-rigid coupling) and tilts towards its heavy side; the scripted pour of
    envs/examples/pictures.py then fills the target."""
    sys.path.insert(0, str(ROOT / "envs" / "examples"))
    try:
        from pictures import scripted
    finally:
        sys.path.pop(0)
    from sphere_envs.tasks import Pour

    env = SPHereEnv("Pour", device=DEVICE)
    env.reset(seed=0)
    sim = env.task.sim
    for _ in range(8):
        _, _, _, _, info = env.step(np.zeros(3, np.float32))
    assert info["in_cup"] == 1.0
    water = sim.fluid_per_world * float(sim.model.particle_mass.numpy()[sim.fluid_local[0]])
    sag = float(sim.body_pose[0, 1] - sim.body_state()[0, 1])
    expected = (Pour.CUP_MASS + water) * 9.81 / Pour.STIFFNESS[0]
    assert abs(sag - expected) < 0.1 * expected, (sag, expected)  # 2.57 mm against 2.55 mm
    assert sim.body_state()[0, 2] < -0.003  # the water and the cup hang off the pivot on the -x side
    env.reset(seed=0)
    k, term, trunc = 0, False, False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(scripted("Pour", k).astype(np.float32))
        k += 1
    assert term and info["is_success"], (k, info["fraction_in_target"], info["spilled"])
    assert info["spilled"] < 0.1


def test_cloth_holds_water():
    """Two-way fluid-cloth contact: the water dropped into ClothTransport's cloth stays in it (it would all
    fall through a cloth the fluid does not see) and the cloth sags under it."""
    env = SPHereEnv("ClothTransport", device=DEVICE)
    env.reset(seed=0)
    sim = env.task.sim
    sag0 = sim.gather(sim.cloth_local)[0, :, 2].min()
    for _ in range(10):
        _, _, term, trunc, info = env.step(np.zeros(6, np.float32))
    assert not (term or trunc or info["diverged"])
    cloth = sim.gather(sim.cloth_local)[0]
    fluid, active = env.task.fluid_positions()
    above = active[0] & (fluid[0, :, 2] > cloth[:, 2].min() - 0.5 * env.task.spacing)
    assert info["spilled"] < 0.3 and above.mean() > 0.7, (info["spilled"], above.mean())
    assert cloth[:, 2].min() < sag0 - 0.002  # the water's weight pulls the cloth down
    assert info["fluid_cloth_contact"] == "coupling" and info["fluid_cloth_crossings"] == 0


def test_cloth_catches_the_jet():
    """ClothCatch with the handles still: the jet lands on the cloth and stays there, nothing crosses it and
    the cloth stays slow (a guard for the contact: FluidClothCoupling's last pass, projecting every particle
    still behind a triangle in full, added up on the light cloth vertices and threw one at 118 m/s, see
    envs.md)."""
    env = SPHereEnv("ClothCatch", device=DEVICE)
    env.reset(seed=0)
    sim = env.task.sim
    for _ in range(14):
        _, _, term, trunc, info = env.step(np.zeros(12, np.float32))
        assert not (term or trunc or info["diverged"]), info["divergence_cause"]
        assert sim.cloth_speed.max() < 10.0
    assert info["emitted"] > 0.6 and info["fluid_cloth_crossings"] == 0
    assert info["fraction_in_target"] > 0.5 * info["emitted"], info  # most of what fell is on the cloth


def test_invalid_arguments():
    with pytest.raises(ValueError, match="obs_mode"):
        SPHereEnv("Pour", obs_mode="pixels", device=DEVICE)
    with pytest.raises(KeyError):
        SPHereEnv("Juggle", device=DEVICE)
    assert sphere_envs.NAMESPACE == "SPHere"
