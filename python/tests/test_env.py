"""The single env: Gymnasium's checker, spaces, step, info, render, and
bad arguments (Python exceptions naming the problem, never a crash)."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robocraft

# Gymnasium's checker prints two advisory warnings for this env, both true
# of its spec: the observation space has unbounded components (joint
# velocities, gyro, head height), and the action space is in rad/s
# ([-2π, 2π], the Rust env's and the reference env's), not [-1, 1]
# (SB3's SAC and sbx rescale actions themselves). Anything else fails.
ADVISORY = (
    "A Box observation space minimum value is -infinity",
    "A Box observation space maximum value is infinity",
    "For Box action spaces, we recommend using a symmetric and normalized space",
)


def checker_warnings(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("robot", ["bez1", "bez2", "sigmaban"])
def test_gymnasium_check_env_passes_with_only_the_advisory_warnings(robot, fast_config):
    env = gymnasium.make(robocraft.ENV_ID, robot=robot, config=fast_config, render_mode="rgb_array")
    messages = checker_warnings(env.unwrapped)
    unexpected = [m for m in messages if not any(a in m for a in ADVISORY)]
    assert not unexpected, unexpected
    env.close()


def test_spaces_are_the_rust_envs_float32_boxes():
    env = robocraft.FallRecoveryEnv("bez1")
    assert env.observation_space.shape == (27,) and env.action_space.shape == (5,)
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    assert np.allclose(env.action_space.high, 2 * math.pi) and np.allclose(env.action_space.low, -2 * math.pi)
    low, high = env.observation_space.low, env.observation_space.high
    assert np.allclose(high[22:], 2 * math.pi)  # previous action
    assert np.allclose(high[15:18], math.pi)  # trunk roll, pitch, yaw
    assert np.isinf(high[5:10]).all()  # joint velocities


def test_step_returns_the_five_tuple_with_reward_terms_and_success(fast_config):
    env = gymnasium.make(robocraft.ENV_ID, robot="bez1", config=fast_config)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (27,)
    assert {"head_height", "fall_index"} <= set(info)
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
        terms = [info[k] for k in ("reward/up", "reward/pitch", "reward/vel", "reward/var", "reward/collision")]
        assert reward == pytest.approx(sum(terms), abs=1e-9)
        if terminated or truncated:
            break
    assert steps <= 20  # 1 s at 20 Hz
    assert isinstance(info["success"], bool) and "head_ratio" in info


def test_render_is_an_rgb_array_of_the_requested_size(fast_config):
    env = robocraft.FallRecoveryEnv("bez1", config=fast_config, render_mode="rgb_array", width=320, height=240)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.render()
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (240, 320, 3) and first.dtype == np.uint8
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 20, "a blank picture"
    for _ in range(10):
        env.step(np.full(5, 6.0, dtype=np.float32))
    moved = env.render()
    assert moved.shape == first.shape and np.any(moved != first), "the picture does not follow the state"
    env.close()


def test_render_without_render_mode_warns_and_returns_none():
    env = robocraft.FallRecoveryEnv("bez1")
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert env.render() is None
    assert any("render_mode" in str(w.message) for w in caught)


def test_reset_options_morphology_and_fall(fast_config):
    env = robocraft.FallRecoveryEnv("bez1", config=fast_config)
    space = robocraft.DesignSpace("bez1")
    _, info = env.reset(seed=0)
    base = env.robot_hash
    name = next(n for n in space.names if n.endswith("scale_z"))
    env.reset(seed=0, options={"morphology": {name: 1.1}})
    tall = env.robot_hash
    assert tall != base
    path, digest = space.apply({name: 1.1})
    assert digest == tall
    env.reset(seed=0, options={"morphology": str(path)})
    assert env.robot_hash == tall
    x = space.point({name: 1.1})
    env.reset(seed=0, options={"morphology": x})
    assert env.robot_hash == tall
    _, info = env.reset(seed=0, options={"fall": 5})
    assert info["fall_index"] == 5
    o1, _ = env.reset(seed=1, options={"fall": (7, 2)})
    o2, _ = env.reset(seed=1, options={"fall": (7, 2)})
    assert np.array_equal(o1, o2)
    env.reset(seed=0)
    assert env.robot_hash == base, "a morphology option lasts one episode"


def test_make_with_a_morphology_runs_every_episode_on_it(fast_config):
    space = robocraft.DesignSpace("bez1")
    x = space.sample(seed=1)
    _, digest = space.apply(x)
    env = gymnasium.make(robocraft.ENV_ID, robot="bez1", morphology=x, config=fast_config)
    for s in range(2):
        env.reset(seed=s)
        assert env.unwrapped.robot_hash == digest


def test_config_dict_and_toml_file(tmp_path):
    env = robocraft.FallRecoveryEnv("bez1", config={"episode_seconds": 2.5})
    assert env.max_episode_steps == 50
    path = tmp_path / "run.toml"
    path.write_text("[env]\nepisode_seconds = 5.0\n[env.randomization]\nenabled = false\n")
    env = robocraft.FallRecoveryEnv("bez1", config=path)
    assert env.max_episode_steps == 100


@pytest.mark.parametrize(
    "kwargs, exc, words",
    [
        ({"robot": "no_such_robot"}, ValueError, ["unknown robot 'no_such_robot'", "bez1"]),
        ({"config": {"episode_second": 5}}, ValueError, ["episode_second"]),
        ({"config": {"control_dt": -1}}, ValueError, ["control_dt"]),
        ({"config": {"falls": {"pool_size": "many"}}}, ValueError, ["pool_size"]),
        ({"config": 3}, TypeError, ["config"]),
        ({"render_mode": "human"}, ValueError, ["render_mode"]),
        ({"morphology": [1.0, 2.0]}, ValueError, ["design point", "values"]),
        ({"morphology": {"no_such.scale_x": 1.1}}, ValueError, ["no_such.scale_x"]),
        ({"morphology": "/no/such/file.xml"}, FileNotFoundError, ["/no/such/file.xml"]),
        ({"robot": ["bez1", "bez2"], "morphology": {"x": 1.0}}, ValueError, ["one robot"]),
        ({"robot": []}, ValueError, ["robot"]),
    ],
)
def test_bad_constructor_arguments_are_python_exceptions(kwargs, exc, words):
    with pytest.raises(exc) as e:
        robocraft.FallRecoveryEnv(**kwargs)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_out_of_bounds_design_names_the_parameter():
    space = robocraft.DesignSpace("bez1")
    name = space.names[0]
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        robocraft.FallRecoveryEnv("bez1", morphology={name: 100.0})


def test_malformed_mjcf_surfaces_mujocos_message(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='sphere'/></body></mujoco>")
    with pytest.raises(ValueError, match="MuJoCo"):
        robocraft.FallRecoveryEnv("bez1", morphology=bad)


def test_bad_step_and_reset_arguments_are_python_exceptions(fast_config):
    env = robocraft.FallRecoveryEnv("bez1", config=fast_config)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(5, dtype=np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action has 3 components"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="finite"):
        env.step([0, 0, np.inf, 0, 0])
    with pytest.raises(ValueError):
        env.step("fast")
    with pytest.raises(ValueError, match="unknown_option"):
        env.reset(options={"unknown_option": 1})
    with pytest.raises(ValueError, match="fall"):
        env.reset(options={"fall": "first"})
    with pytest.raises((ValueError, OverflowError, gymnasium.error.Error), match="-1"):
        env.reset(seed=-1)
    # The env still works after every refusal, and ends episodes cleanly.
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, _ = env.step(np.zeros(5, dtype=np.float32))
        if terminated or truncated:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(5, dtype=np.float32))
