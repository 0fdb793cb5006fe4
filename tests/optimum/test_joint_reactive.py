"""``reactive_plan``: every UAV on the cell loads it sees now, on the exact model (MODEL §15)."""

from __future__ import annotations

import numpy as np
import pytest

from multiuav.optimum import JointModel, coordinated_plan, reactive_plan, selfish_plan
from multiuav.optimum.joint_model import coupling_terms
from multiuav.sim.lattice import ActionCodec
from tests.optimum.test_joint import DESTS, FAST, STARTS, TINY_DEST, _fly, tiny


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_one_uav_reactive_is_the_one_uav_optimum(coupling):
    scenario = tiny(True, coupling)
    start = [(150.0, 200.0, 70.0)]
    react = reactive_plan(scenario, start, [TINY_DEST], **FAST)
    alone = selfish_plan(scenario, start, [TINY_DEST], **FAST)
    np.testing.assert_array_equal(react.points, alone.points)
    np.testing.assert_array_equal(react.bands, alone.bands)
    assert react.team_cost == pytest.approx(alone.team_cost, rel=1e-12)


@pytest.mark.parametrize("coupling", ["network_band", "full_buffer"])
def test_reactive_expectations_are_its_flights_without_fading(coupling):
    plan = reactive_plan(tiny(False, coupling), STARTS, DESTS, **FAST)
    flown = _fly(plan, [3])
    for key, exact in (("failures", "failures"), ("steps", "steps"), ("arrived", "arrival")):
        np.testing.assert_array_equal(flown[key][:, 0], plan.expected[exact])


def test_each_reactive_step_minimises_the_cost_with_the_others_where_they_are():
    scenario = tiny(True)
    model = JointModel(scenario, **FAST)
    plan = reactive_plan(scenario, STARTS, DESTS, model=model)
    codec = ActionCodec(2)
    values = {}
    for u in range(3):
        d = int(plan.destinations[u])
        if d not in values:
            from multiuav.optimum.joint_alone import _plan_capped

            values[d] = _plan_capped(model, d, plan.starts[plan.destinations == d])[0]
    t = 2  # every UAV flies at step 2: check u's choice against all 12 actions
    lk = model.links
    for u in range(3):
        others = [v for v in range(3) if v != u]
        costs = []
        for a in range(12):
            move, switch = codec.decode(np.array([a]))
            p2 = int(model.lattice.next_point[plan.points[u, t], move[0]])
            b2 = int(plan.bands[u, t] ^ switch[0])
            cells = np.array([lk.serving_cell[plan.bands[v, t], plan.points[v, t]]
                              for v in others] + [lk.serving_cell[b2, p2]])
            bands = np.array([plan.bands[v, t] for v in others] + [b2])
            share, act = coupling_terms(cells, bands, np.zeros(3, dtype=int), 1, lk.n_cells,
                                        model.full_buffer)
            pf, cr = model.step_terms([b2], [p2], share[-1:], act[-1:])
            ahead = 0.0 if p2 == plan.destinations[u] else values[int(plan.destinations[u])][
                b2, p2]
            costs.append(model.time_cost + model.objective_cost(pf, cr)[0]
                         + model.switch_cost * switch[0] + ahead)
        chosen = codec.encode(
            int(np.flatnonzero(model.lattice.next_point[plan.points[u, t]]
                               == plan.points[u, t + 1])[0]),
            plan.bands[u, t + 1] != plan.bands[u, t])
        assert costs[chosen] == pytest.approx(min(costs), abs=1e-12)


def test_reactive_lies_between_selfish_and_coordinated_here():
    # three UAVs of tiny meeting near one destination (network_band): reacting to the loads
    # gains on selfish, and the joint plan gains more (a measured fact of this episode)
    scenario = tiny(True)
    model = JointModel(scenario, **FAST)
    s = selfish_plan(scenario, STARTS, DESTS, model=model)
    r = reactive_plan(scenario, STARTS, DESTS, model=model)
    c = coordinated_plan(scenario, STARTS, DESTS, model=model)
    assert c.team_cost < r.team_cost < s.team_cost
