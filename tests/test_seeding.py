"""Named random streams: the vectorised SeedSequence hash equals NumPy's."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.seeding import named_pcg64_states, named_rng


def test_vectorised_states_equal_numpys_seed_sequence():
    rng = np.random.default_rng(0)
    seeds = [0, 1, 2**32 - 1, 2**32, 2**63 - 1, 2**64 - 1,
             *rng.integers(0, 2**63, 40).tolist(), *rng.integers(0, 2**16, 10).tolist()]
    states = named_pcg64_states(seeds, "starts", "fading", "x")
    for j, name in enumerate(("starts", "fading", "x")):
        for seed, state in zip(seeds, states[j], strict=True):
            assert state == named_rng(seed, name).bit_generator.state, (seed, name)
    # a reused generator set to a state draws what named_rng draws
    gen = np.random.Generator(np.random.PCG64())
    gen.bit_generator.state = states[1][7]
    np.testing.assert_array_equal(gen.random(5), named_rng(seeds[7], "fading").random(5))


@pytest.mark.parametrize("bad", [-1, 2**64])
def test_vectorised_states_refuse_out_of_range_seeds(bad):
    with pytest.raises(ValueError, match=r"seeds must be integers in \[0, 2\*\*64\)"):
        named_pcg64_states([3, bad], "fading")
