"""The "half" expert: random actions exactly inside its region, base actions elsewhere."""

import numpy as np
import pytest

from tte.experts import make
from tte.experts.half import HalfExpert, make_half, region_mask


class Linear:
    """Deterministic stub base expert: action = clip(obs[:2] * 0.1)."""

    name = "linear"

    def act(self, obs):
        return np.clip(np.asarray(obs)[:2] * 0.1, -1, 1).astype(np.float32)

    def act_batch(self, obs):
        return np.clip(np.asarray(obs)[:, :2] * 0.1, -1, 1).astype(np.float32)


def _obs(n=400, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 8))


def _check(expert, base, obs, mask):
    acts = expert.act_batch(obs)
    ref = base.act_batch(obs)
    assert acts.shape == ref.shape and acts.dtype == np.float32
    assert np.all(np.abs(acts) <= 1.0)
    np.testing.assert_array_equal(acts[~mask], ref[~mask])
    assert np.all(np.any(acts[mask] != ref[mask], axis=1))
    # uniform on [-1, 1]: spread over the whole box, mean near 0
    assert acts[mask].min() < -0.8 and acts[mask].max() > 0.8
    assert abs(acts[mask].mean()) < 0.15


def test_default_region_is_x_negative():
    obs = _obs()
    expert = make_half(Linear(), seed=0)
    _check(expert, Linear(), obs, obs[:, 0] < 0)


def test_half_of_ppo_by_name():
    obs = _obs(200)
    expert = make("half", seed=1)
    assert expert.name == "half(ppo)"
    _check(expert, make("ppo"), obs, obs[:, 0] < 0)


@pytest.mark.parametrize(
    "region, mask_fn",
    [
        ((1, "ge", 0.25), lambda o: o[:, 1] >= 0.25),
        ((2, "gt", -0.5), lambda o: o[:, 2] > -0.5),
        (lambda o: np.abs(o[:, 0]) < 0.5, lambda o: np.abs(o[:, 0]) < 0.5),
    ],
)
def test_custom_region(region, mask_fn):
    obs = _obs()
    expert = HalfExpert(Linear(), region=region, seed=0)
    _check(expert, Linear(), obs, mask_fn(obs))


def test_act_batch_agrees_with_act():
    obs = _obs(50)
    a = make_half(Linear(), seed=5)
    b = make_half(Linear(), seed=5)
    batch = a.act_batch(obs)
    single = np.stack([b.act(o) for o in obs])
    np.testing.assert_array_equal(batch, single)


def test_seeded_reproducible():
    obs = _obs(50)
    np.testing.assert_array_equal(
        make_half(Linear(), seed=3).act_batch(obs), make_half(Linear(), seed=3).act_batch(obs)
    )


def test_region_mask_errors():
    with pytest.raises(ValueError, match="unknown region op"):
        region_mask((0, "eq", 0.0), _obs(3))
    with pytest.raises(ValueError, match="base_options"):
        make_half(Linear(), deterministic=False)
