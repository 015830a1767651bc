"""The design space for Python optimisers."""

import numpy as np
import pytest

import robocraft


@pytest.fixture(scope="module")
def space():
    return robocraft.DesignSpace("bez1")


def test_names_bounds_and_initial_design(space):
    assert space.dim == len(space.names) == len(space.low) == len(space.high) > 0
    assert len(set(space.names)) == space.dim
    assert (space.low <= 1).all() and (space.high >= 1).all() and (space.low < space.high).all()
    assert np.array_equal(space.initial, np.ones(space.dim))
    kinds = {p["kind"] for p in space.parameters()}
    assert {"scale_x", "scale_y", "scale_z", "mass"} <= kinds
    assert space.bounds[space.names[0]] == (space.low[0], space.high[0])
    assert space.names[0] in space.describe()


def test_sample_is_seeded_and_within_bounds(space):
    xs = space.sample(50, seed=1)
    assert xs.shape == (50, space.dim)
    assert (xs >= space.low).all() and (xs <= space.high).all()
    assert np.array_equal(xs, space.sample(50, seed=1))
    assert not np.array_equal(xs, space.sample(50, seed=2))
    assert space.sample(seed=1).shape == (space.dim,)


def test_unit_box_round_trip_with_the_initial_design_at_the_centre(space):
    assert np.allclose(space.to_unit(space.initial), 0.5)
    x = space.sample(seed=5)
    assert np.allclose(space.from_unit(space.to_unit(x)), x)
    assert np.allclose(space.from_unit(np.zeros(space.dim)), space.low)
    assert np.allclose(space.from_unit(np.ones(space.dim)), space.high)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        space.from_unit(np.full(space.dim, 1.5))


def test_apply_writes_one_mjcf_named_by_its_hash(space):
    x = space.sample(seed=7)
    path, digest = space.apply(x)
    assert path.name == f"{digest}.xml" and path.is_file() and len(digest) == 64
    assert path.parent == space.store
    again, digest2 = space.apply(x.tolist())
    assert (again, digest2) == (path, digest)
    other, digest3 = space.apply(space.sample(seed=8))
    assert digest3 != digest
    named = space.named(x)
    assert space.apply(named)[1] == digest
    assert "<mujoco" in path.read_text()[:200]


def test_dict_designs_leave_other_parameters_at_one(space):
    name = space.names[2]
    x = space.point({name: 1.05})
    assert x[2] == 1.05 and np.count_nonzero(x != 1.0) == 1


@pytest.mark.parametrize(
    "bad, words",
    [
        (lambda s: [1.0] * (s.dim + 1), ["values"]),
        (lambda s: {s.names[0]: 99.0}, [None]),
        (lambda s: {"knee.scale_w": 1.0}, ["knee.scale_w"]),
        (lambda s: [float("nan")] * s.dim, [None]),
        (lambda s: "not_a_design.xml", ["no design point"]),
        (lambda s: 3, ["design vector"]),
    ],
)
def test_bad_designs_are_value_errors_naming_the_problem(space, bad, words):
    x = bad(space)
    with pytest.raises((ValueError, FileNotFoundError)) as e:
        space.apply(x)
    for w in words:
        w = w or space.names[0]
        assert w in str(e.value), str(e.value)


def test_unknown_robot():
    with pytest.raises(ValueError, match="unknown robot"):
        robocraft.DesignSpace("nobody")
