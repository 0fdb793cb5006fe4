"""The simulator alone (no env, no spaces): the step order of MODEL §10, each band rule, the
start facts, arrival, truncation, blocked moves, and the radio-map views it shares."""

from __future__ import annotations

import numpy as np
import pytest

import multiuav
from multiuav.physics.scene import interference_mask
from multiuav.sim import MOVES, Simulator
from multiuav.sim.band_rules import oracle_band

# Without fading the link at a point on a band is a function of (point, band) alone (one UAV).
STILL = multiuav.get_scenario("tiny", {"channel": {"fading": False}})
PLUS_X, MINUS_X, UP = 0, 1, 4


def _link_at(pos, band, policy="sub6"):
    """(rate, failure) of one UAV placed at ``pos`` on ``band`` (the start facts of a reset)."""
    sim = Simulator(STILL, 1, policy)
    start = sim.start_facts(sim.reset(0, starts={0: np.asarray(pos)}, bands={0: band}))
    return float(start.rate_bps[0]), bool(start.failure[0])


def test_start_facts_are_the_link_of_the_start():
    sim = Simulator(multiuav.get_scenario("tiny"), 3, "blind")
    state = sim.reset(4)
    r = sim.start_facts(state)
    uav = np.arange(3)
    assert r.acted.all() and not (r.switched | r.blocked | r.terminated | r.truncated).any()
    np.testing.assert_array_equal(r.rate_bps, state.link.rate_bps[uav, state.band])
    np.testing.assert_array_equal(r.failure, r.rate_bps < sim.threshold_bps[state.band])
    du = r.serving_cell // sim.n_sectors
    los = sim.radio_map.los[state.pos[:, 0], state.pos[:, 1], state.pos[:, 2], du]
    np.testing.assert_array_equal(r.los, los)
    assert not r.reward.any() and r.terms.shape == (3, 5)


def test_smart_switches_before_the_move_and_the_link_is_at_the_new_point():
    sim = Simulator(STILL, 1, "smart")
    state = sim.reset(1)
    band0, pos0 = int(state.band[0]), state.pos[0].copy()
    move = PLUS_X if pos0[0] + 1 < sim.shape[0] else MINUS_X
    r = sim.step(state, np.array([move]), np.array([True]))
    assert r.switched[0] and state.band[0] == 1 - band0
    np.testing.assert_array_equal(state.pos[0], pos0 + MOVES[move])
    assert (float(r.rate_bps[0]), bool(r.failure[0])) == _link_at(state.pos[0], 1 - band0)
    r = sim.step(state, np.array([UP if state.pos[0, 2] == 0 else 5]), None)  # None: no switch
    assert not r.switched[0] and state.band[0] == 1 - band0


def test_blind_switch_is_pending_from_a_failure_to_the_next_step():
    sim = Simulator(STILL, 1, "blind")
    state = sim.reset(2)
    rng = np.random.default_rng(0)
    seen = 0
    while state.flying.any():
        band_before, failed_before = int(state.band[0]), bool(state.pending_switch[0])
        r = sim.step(state, rng.integers(0, 6, size=1), np.array([True]))  # requests ignored
        assert r.switched[0] == failed_before
        assert int(state.band[0]) == (1 - band_before if failed_before else band_before)
        assert state.pending_switch[0] == r.failure[0]
        seen += int(r.switched[0])
    assert seen > 0


@pytest.mark.parametrize("policy", ["optimal", "max_rate"])
def test_oracle_rules_choose_the_band_after_the_link(policy):
    sim = Simulator(STILL, 1, policy)
    state = sim.reset(3)
    rng = np.random.default_rng(1)
    while state.flying.any():
        band_before = state.band.copy()
        r = sim.step(state, rng.integers(0, 6, size=1))
        rates = r.rates_bps[0]
        if policy == "optimal":
            want = oracle_band(r.rates_bps, band_before, sim.threshold_bps, r.acted)[0]
        else:
            want = 1 - band_before[0] if rates[1 - band_before[0]] > rates[band_before[0]] \
                else band_before[0]
        assert state.band[0] == want and r.switched[0] == (want != band_before[0])
        assert r.rate_bps[0] == rates[want]


@pytest.mark.parametrize("policy,band", [("sub6", 0), ("mmwave", 1)])
def test_single_band_rules_keep_their_band(policy, band):
    sim = Simulator(STILL, 2, policy)
    state = sim.reset(5)
    assert (state.band == band).all()
    while state.flying.any():
        r = sim.step(state, np.array([0, 2]), np.array([True, True]))
        assert (state.band == band).all() and not r.switched.any()


def test_arrival_terminates_and_the_finished_slot_is_ignored():
    sim = Simulator(STILL, 2, "sub6")
    dest = sim.fixed_dest
    state = sim.reset(0, starts={0: dest - MOVES[PLUS_X], 1: np.array([0, 0, 0])})
    r = sim.step(state, np.array([PLUS_X, PLUS_X]))
    assert r.terminated.tolist() == [True, False] and state.arrived.tolist() == [True, False]
    assert state.flying.tolist() == [False, True] and r.terms[0, 4] == 1.0
    pos0 = state.pos[0].copy()
    r = sim.step(state, np.array([MINUS_X, PLUS_X]))
    np.testing.assert_array_equal(state.pos[0], pos0)  # not flying: does not move
    assert not r.acted[0] and r.reward[0] == 0.0 and r.rate_bps[0] == 0.0


def test_truncation_at_the_k_th_move_and_step_after_the_end_raises():
    sim = Simulator(STILL, 1, "sub6")
    state = sim.reset(0, starts={0: np.array([0, 0, 0])})
    for t in range(1, sim.max_moves + 1):
        r = sim.step(state, np.array([MINUS_X]))  # blocked at x = 0: never arrives
        assert r.blocked[0] and r.truncated[0] == (t == sim.max_moves)
    assert state.t == sim.max_moves and not state.flying.any() and not state.arrived.any()
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(state, np.array([PLUS_X]))


def test_blocked_moves_keep_the_point_and_count_as_moves():
    sim = Simulator(STILL, 1, "sub6")
    top = sim.shape - 1
    state = sim.reset(0, starts={0: np.array([0, top[1], top[2]])})
    for move, blocked in ((MINUS_X, True), (2, True), (UP, True), (PLUS_X, False)):
        before = state.pos.copy()
        r = sim.step(state, np.array([move]))
        assert r.blocked[0] == blocked and np.array_equal(state.pos, before) == blocked
    assert state.t == 4


def test_two_scenarios_alternating_share_their_views_without_rebuilding():
    tiny, other = multiuav.get_scenario("tiny"), multiuav.get_scenario("tiny", {"seed": 9})
    first = Simulator(tiny, 1, "smart")
    second = Simulator(other, 1, "smart")
    again = Simulator(tiny, 2, "blind")
    assert first.radio_map is again.radio_map
    assert again._interferer_flat is first._interferer_flat
    assert again._signal_flat is first._signal_flat
    assert second._interferer_flat is not first._interferer_flat
    views = first.radio_map.point_powers(interference_mask(tiny))
    assert views[0] is first._interferer_flat and not views[0].flags.writeable
