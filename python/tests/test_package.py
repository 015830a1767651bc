"""The installed wheel is self-contained: code, MuJoCo and data come from
site-packages, not from the checkout."""

from pathlib import Path

import gymnasium

import robocraft

REPO = Path(__file__).resolve().parents[2]


def test_imports_the_installed_wheel_not_the_source_tree():
    here = Path(robocraft.__file__).resolve()
    assert "site-packages" in here.parts, here
    assert REPO / "python" not in here.parents, here


def test_mujoco_and_assets_come_from_installed_packages():
    assert robocraft.MUJOCO_PATH.name == "libmujoco.so.3.17.0"
    assert "site-packages" in robocraft.MUJOCO_PATH.parts
    assets = robocraft.assets_dir().resolve()
    assert assets == Path(robocraft.__file__).resolve().parent / "assets"
    assert (assets / "robots" / "bez1" / "profile.toml").is_file()
    assert (assets / "policy" / "agent.json").is_file()
    assert robocraft.Policy.load().path.resolve() == assets / "policy"


def test_the_seven_bundled_robots_resolve():
    names = robocraft.available_robots()
    for r in ["bez1", "bez2", "bez3", "op3_rot", "sigmaban", "wolfgang", "nugus"]:
        assert r in names


def test_registered_with_gymnasium():
    assert robocraft.ENV_ID in gymnasium.registry
    spec = gymnasium.spec(robocraft.ENV_ID)
    assert spec.vector_entry_point == "robocraft.vector:FallRecoveryVectorEnv"
