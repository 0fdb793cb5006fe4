"""Fourier input features of the Q-network."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from train.features import FourierFeatures


def test_fourier_features_values_and_shape():
    space = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
    ext = FourierFeatures(space, n_frequencies=4)
    assert ext.features_dim == 3 * (1 + 2 * 4)
    obs = th.tensor([[0.25, 0.5, 1.0]])
    out = ext(obs)[0].numpy()
    np.testing.assert_allclose(out[:3], [0.25, 0.5, 1.0])
    scales = np.pi * 2.0 ** np.arange(4)
    np.testing.assert_allclose(out[3:15], np.sin(np.outer([0.25, 0.5, 1.0], scales)).ravel(),
                               atol=1e-6)
    np.testing.assert_allclose(out[15:], np.cos(np.outer([0.25, 0.5, 1.0], scales)).ravel(),
                               atol=1e-6)


def test_fourier_features_separate_adjacent_lattice_cells():
    # Adjacent cells of the paper lattice (1/200 apart) differ by O(1) in the top frequency.
    ext = FourierFeatures(spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32), n_frequencies=8)
    a, b = ext(th.tensor([[100 / 200]])), ext(th.tensor([[101 / 200]]))
    assert float((a - b).abs().max()) > 0.5


def test_bad_frequency_count():
    with pytest.raises(ValueError, match="n_frequencies"):
        FourierFeatures(spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32), n_frequencies=-1)


def test_lattice_one_hot_codes_each_cell():
    from train.features import LatticeOneHot

    space = spaces.Box(0.0, 1.0, shape=(4,), dtype=np.float32)  # position + band
    ext = LatticeOneHot(space, lattice_shape=(201, 201, 7))
    assert ext.features_dim == 201 + 201 + 7 + 1
    obs = th.tensor([[100 / 200, 101 / 200, 3 / 6, 1.0]], dtype=th.float32)
    out = ext(obs)[0]
    assert out[100] == 1 and out[201 + 101] == 1 and out[402 + 3] == 1 and out[-1] == 1.0
    assert float(out[:-1].sum()) == 3.0
    with pytest.raises(ValueError, match="lattice shape"):
        LatticeOneHot(space, lattice_shape=(10, 10))


def test_input_encodings_build(tmp_path):
    from train.config import TrainConfig
    from train.model import policy_kwargs

    for encoding in ("fourier", "onehot", "raw"):
        kwargs = policy_kwargs(TrainConfig(scenario="tiny", input_encoding=encoding))
        assert ("features_extractor_class" in kwargs) == (encoding != "raw")
    with pytest.raises(ValueError, match="input_encoding"):
        TrainConfig(input_encoding="magic")


def test_fourier_features_of_chosen_inputs_leave_the_others_as_they_are():
    space = spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32)
    ext = FourierFeatures(space, n_frequencies=2, encoded=[0])
    assert ext.features_dim == 3 + 2 * 2
    out = ext(th.tensor([[0.25, 0.5, 1.0]]))[0].numpy()
    np.testing.assert_allclose(out[:3], [0.25, 0.5, 1.0])
    np.testing.assert_allclose(out[3:5], np.sin(0.25 * np.pi * np.array([1, 2])), atol=1e-6)
    np.testing.assert_allclose(out[5:], np.cos(0.25 * np.pi * np.array([1, 2])), atol=1e-6)
    for bad in ([], [3], [0, 0]):
        with pytest.raises(ValueError, match="encoded"):
            FourierFeatures(space, n_frequencies=2, encoded=bad)


def test_fourier_features_config_names_observed_features():
    from train.config import TrainConfig
    from train.model import policy_kwargs

    config = TrainConfig(scenario="tiny", n_uavs=2, obs_features=["position", "band", "load"],
                         fourier_features=["position"])
    assert policy_kwargs(config)["features_extractor_kwargs"]["encoded"] == [0, 1, 2]
    with pytest.raises(ValueError, match="fourier_features"):
        policy_kwargs(config.replace(fourier_features=["destination"]))
