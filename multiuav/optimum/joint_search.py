"""The search of :func:`multiuav.optimum.joint.coordinated_plan` (MODEL §15): iterated best
response of single UAVs (:mod:`multiuav.optimum.joint_br`) and of pairs
(:mod:`multiuav.optimum.joint_pair`) on the team cost, from several starting plans."""

from __future__ import annotations

import time

import numpy as np

from multiuav.optimum.joint_alone import alone_paths
from multiuav.optimum.joint_br import OtherPlans, best_response
from multiuav.optimum.joint_model import JointPaths, arrival_steps, evaluate_joint
from multiuav.optimum.joint_pair import pair_response

__all__ = ["coordinate"]


class _Search:
    """Iterated best response on a joint plan: single UAVs (:mod:`.joint_br`), then pairs
    that share a cell (:mod:`.joint_pair`); a move is kept when it lowers the exact team cost
    by more than ``tol``."""

    def __init__(self, model, dest, options, bar):
        self.model, self.dest, self.bar = model, dest, bar
        self.radius, self.slack = options["radius"], options["slack"]
        self.team, self.tol = options["team"], options["tol"]
        self.pairs, self.pair_margin = options["pairs"], options["pair_margin"]
        self.best_responses = self.pair_moves = self.pair_accepted = 0
        self.corridor_states = self.pair_states = 0
        self.max_prediction_error = 0.0

    def steps(self, pts, uavs):
        return arrival_steps(JointPaths(pts, pts, self.dest[uavs]), self.model.max_moves)[0]

    def team_cost(self, pts, bds) -> float:
        e = evaluate_joint(self.model, JointPaths(pts, bds, self.dest))
        return float(e["cost"].sum())

    def _tick(self):
        if self.bar is not None:
            self.bar.update()

    def respond(self, pts, bds, u, present):
        """u's best response to the UAVs ``present`` (bool (N,), u excluded)."""
        others = present.copy()
        others[u] = False
        o = np.flatnonzero(others)
        plans = OtherPlans.of(self.model, pts[o], bds[o], self.steps(pts[o], o))
        br = best_response(self.model, plans, pts[u], bds[u], int(self.dest[u]), self.radius,
                           self.slack, self.team)
        self.best_responses += 1
        self.corridor_states += br.corridor
        self._tick()
        return br

    def sequential(self, pts, bds, order):
        """Prioritised planning: each UAV of ``order`` best-responds to those before it."""
        pts, bds = pts.copy(), bds.copy()
        present = np.zeros(self.dest.size, dtype=bool)
        for u in order:
            br = self.respond(pts, bds, u, present)
            pts[u], bds[u] = br.points, br.bands
            present[u] = True
        return pts, bds

    def _accept(self, pts, bds, cost, rows, new_p, new_b, predicted):
        """The plan with ``rows`` replaced, if it lowers the team cost by more than tol."""
        cand_p, cand_b = pts.copy(), bds.copy()
        cand_p[rows], cand_b[rows] = new_p, new_b
        new_cost = self.team_cost(cand_p, cand_b)
        if self.team:
            self.max_prediction_error = max(self.max_prediction_error,
                                            abs((cost - new_cost) - predicted))
        if cost - new_cost > self.tol or not self.team:
            return cand_p, cand_b, new_cost
        return None

    def single_pass(self, pts, bds, cost, order):
        improved = False
        everyone = np.ones(self.dest.size, dtype=bool)
        for u in order:
            br = self.respond(pts, bds, u, everyone)
            if br.current - br.value <= self.tol:
                continue
            got = self._accept(pts, bds, cost, [u], br.points[None], br.bands[None],
                               br.current - br.value)
            if got is not None:
                pts, bds, cost = got
                improved = True
        return pts, bds, cost, improved

    def candidate_pairs(self, pts, bds):
        """(u, v, t0, t1) of the pairs that share a cell at some step (most shared steps
        first, at most ``pairs``), the window their shared steps ± ``pair_margin``; two UAVs:
        their whole episodes."""
        n, k_max = self.dest.size, self.model.max_moves
        steps = self.steps(pts, np.arange(n))
        if n == 2:
            return [(0, 1, 1, int(steps.max()))]
        t = np.arange(1, k_max + 1)
        flying = t[None, :] <= steps[:, None]
        cells = self.model.links.serving_cell[bds[:, 1:], pts[:, 1:]]
        out = []
        for u in range(n):
            for v in range(u + 1, n):
                shared = flying[u] & flying[v] & (cells[u] == cells[v])
                if not shared.any():
                    continue
                hit = np.flatnonzero(shared) + 1
                t0 = max(1, int(hit[0]) - self.pair_margin)
                t1 = min(int(max(steps[u], steps[v])), int(hit[-1]) + self.pair_margin)
                out.append((int(shared.sum()), u, v, t0, t1))
        out.sort(key=lambda r: -r[0])
        return [r[1:] for r in out[:self.pairs]]

    def pair_pass(self, pts, bds, cost):
        improved = False
        n = self.dest.size
        for u, v, t0, t1 in self.candidate_pairs(pts, bds):
            o = np.setdiff1d(np.arange(n), [u, v])
            plans = OtherPlans.of(self.model, pts[o], bds[o], self.steps(pts[o], o))
            rows = [u, v]
            pr = pair_response(self.model, plans, pts[rows], bds[rows], self.dest[rows],
                               self.steps(pts[rows], rows), t0, t1, self.radius, self.slack)
            self.pair_moves += 1
            self.pair_states += pr.states
            self._tick()
            if pr.current - pr.value <= self.tol:
                continue
            got = self._accept(pts, bds, cost, rows, pr.points, pr.bands,
                               pr.current - pr.value)
            if got is not None:
                pts, bds, cost = got
                improved = True
                self.pair_accepted += 1
        return pts, bds, cost, improved

    def improve(self, pts, bds, order, n_rounds):
        """Rounds (a pass of single best responses in ``order``, then, where it found
        nothing, a pass of pair moves) until a round improves the team cost by no more than
        ``tol`` (converged) or ``n_rounds`` (round cap)."""
        pts, bds = pts.copy(), bds.copy()
        cost = self.team_cost(pts, bds)
        best = (cost, pts.copy(), bds.copy())
        per_round, stopped, rounds = [cost], "round_cap", 0
        for _ in range(n_rounds):
            rounds += 1
            pts, bds, cost, improved = self.single_pass(pts, bds, cost, order)
            if not improved and self.team and self.pairs:
                pts, bds, cost, improved = self.pair_pass(pts, bds, cost)
            if cost < best[0]:
                best = (cost, pts.copy(), bds.copy())
            per_round.append(cost)
            if not improved:
                stopped = "converged"
                break
        return best[1], best[2], best[0], {"rounds": rounds, "stopped": stopped,
                                           "costs_per_round": per_round}


def _orders(starts, n, selfish_costs, seed):
    out = {}
    for name in starts:
        if name == "selfish":
            out[name] = None
        elif name == "index":
            out[name] = list(range(n))
        elif name == "reverse":
            out[name] = list(range(n))[::-1]
        elif name == "cost":
            out[name] = np.argsort(-selfish_costs, kind="stable").tolist()
        elif name.startswith("random"):
            rng = np.random.default_rng([seed, len(out)])
            out[name] = rng.permutation(n).tolist()
        else:
            raise ValueError(f"unknown starting plan {name!r}: use 'selfish', 'index', "
                             "'reverse', 'cost' or 'random<k>'")
    return out


def coordinate(model, start, dest, options, progress):
    """The coordinated smart plan: (points, bands, info) (``coordinated_plan``'s)."""
    n = start.size
    self_pts, self_bds = alone_paths(model, start, dest, progress)
    selfish = evaluate_joint(model, JointPaths(self_pts, self_bds, dest))
    orders = _orders(options["restarts"], n, selfish["cost"], options["seed"])
    bar = None
    if progress:
        import sys

        from tqdm.auto import tqdm

        bar = tqdm(desc=f"joint plan N={n} ({len(orders)} starts)", unit="move",
                   file=sys.stderr)
    search = _Search(model, dest, options, bar)
    runs, best = {}, None
    for name, order in orders.items():
        t0 = time.perf_counter()
        if order is None:
            pts, bds = self_pts, self_bds
            order = list(range(n))
        else:
            pts, bds = search.sequential(self_pts, self_bds, order)
        pts, bds, cost, run = search.improve(pts, bds, order, options["n_rounds"])
        run.update(team_cost=cost, seconds=time.perf_counter() - t0)
        runs[name] = run
        if best is None or cost < best[0] - 1e-12:
            best = (cost, pts, bds, name)
    if bar is not None:
        bar.close()
    cost, pts, bds, name = best
    run = runs[name]
    info = {"method": "coordinated", "rounds": run["rounds"], "stopped": run["stopped"],
            "tolerance": options["tol"], "costs_per_round": run["costs_per_round"],
            "runs": runs, "best_start": name, "selfish_team_cost": float(selfish["cost"].sum()),
            "corridor": {"radius": options["radius"], "slack": options["slack"],
                         "states": search.corridor_states},
            "best_responses": search.best_responses, "team": options["team"],
            "pair_moves": search.pair_moves, "pair_moves_accepted": search.pair_accepted,
            "pair_states": search.pair_states,
            "max_prediction_error": search.max_prediction_error,
            "evaluations": model.evaluations}
    return pts, bds, info


