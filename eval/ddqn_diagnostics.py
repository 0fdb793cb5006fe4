"""What the paper's Double DQN does as it trains: its Q-network, target network and replay
buffer inspected every ``--every`` slot-steps against the exact optimum (one-UAV tasks whose
network sees (position, band), and possibly the time, so the greedy policy is a function of
(band, point, moves done) and can be followed on the lattice without fading; the lattice-wide
Q-values are those at the start, 0 moves done).

    python -m eval.ddqn_diagnostics --config tiny_smart --total 310000 --every 10000

The run is :func:`train.run.train`'s (the same env, model and seed, without its evaluations
and checkpoints). At every snapshot, on the scenario's lattice:

* ``greedy_arrival``: the share of the start region's states (initial band) whose greedy path
  reaches the destination within K moves; ``loop_distance``: the median lattice distance to
  the destination of the points where the other paths end (where they loop);
* near the destination (1–3 lattice steps, both bands): ``gap_near`` the mean action gap of the
  network (best − second best Q), ``wrong_near`` the share whose greedy action is not an
  optimal one of the exact Q*, ``q_error_near`` the mean |max Q − max Q*|, ``gap_star_near``
  the mean action gap of Q* (what the errors must stay below); ``q_error_start`` the same
  error over the start region and ``q_bias_start`` its signed mean (max Q − max Q*);
  ``q_near`` / ``q_star_near`` the mean max Q and max Q*;
* ``target_gap``: mean |Q − Q_target| of the greedy action over the start region, and
  ``target_age`` the env steps since the target network was last copied;
* on up to 20 000 replay transitions, the TD error δ = r + (1 − d) Q_target(s', argmax Q(s'))
  − Q(s, a) (γ from the config; d = 1 only at arrival: truncations bootstrap), mean and mean
  |δ|, split into ``terminal`` (arrival), ``truncated`` (the K-th move) and ``other``;
* ``replay_near``: the share of replay states within 3 lattice steps of the destination,
  ``replay_distance`` their mean distance.

Writes ``diagnostics.csv`` and ``diagnostics.png`` (the curves) into ``--out``.
``--compare DIR ...`` trains nothing and draws several such folders' curves in one figure
(``--out/comparison.png``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from multiuav.fileio import atomic_write_text, cli_errors, save_figure

__all__ = ["Diagnostics", "compare_figure", "main", "read_rows"]

NEAR = 3  # lattice steps: "near the destination"


class Diagnostics:
    """The lattice-wide quantities of one task (module docstring), computed from a model."""

    def __init__(self, config) -> None:
        from multiuav.optimum import get_step_costs, solve
        from multiuav.sim.reward import reward_weights
        from train.dyna.model import expected_reward
        from train.envs import make_env_fn

        env = make_env_fn(config)()
        features = tuple(env.obs_codec.features)
        if features not in (("position", "band"), ("position", "band", "time")) \
                or env.n_uavs != 1:
            raise ValueError("the diagnostics need a one-UAV task whose network sees (position, "
                             f"band) and possibly the time; got {env.n_uavs} UAVs, "
                             f"{list(features)}")
        self.timed = "time" in features
        self.config, self.env = config, env
        problem = env.sim.problem
        self.problem, self.lattice = problem, problem.lattice
        n = self.lattice.n_points
        self.dest = int(problem.dest_point)
        coords = self.lattice.coords
        self.distance = np.abs(coords - coords[self.dest]).sum(axis=1)
        band = np.repeat([0, 1], n)
        point = np.tile(np.arange(n), 2)
        self.obs = self.encode(point, band, 0)
        # the exact Q* in the env's reward units (its shaping included): Q*(s, a) = r(s, a) +
        # G*(s'), G* = the optimum's return to the destination
        scenario = env.scenario
        reward = scenario.reward
        optimum = solve(scenario, "smart")
        costs, _ = get_step_costs(scenario)
        v = np.asarray(optimum.value)
        arrive = np.arange(n) != self.dest
        g_star = -v + reward.progress * self.distance + reward.arrival * arrive
        a = problem.actions.n
        move, switch = problem.actions.decode(np.arange(a))
        nxt = self.lattice.next_point[point[:, None], move[None]]  # (2P, A)
        b2 = np.where(switch[None].astype(bool), 1 - band[:, None], band[:, None])
        r = expected_reward(reward_weights(reward),
                            (self.distance[point][:, None] - self.distance[nxt]).ravel(),
                            (nxt == self.dest).ravel(), np.broadcast_to(switch, nxt.shape).ravel(),
                            np.asarray(costs.c_rate)[b2, nxt].ravel()).reshape(nxt.shape)
        self.q_star = r + g_star[b2, nxt]
        self.q_star[point == self.dest] = 0.0
        self.band, self.point = band, point
        d = self.distance[point]
        self.near = (d >= 1) & (d <= NEAR)
        top2 = np.sort(self.q_star[self.near], axis=1)[:, -2:]
        self.gap_star_near = float((top2[:, 1] - top2[:, 0]).mean())
        starts = problem.start_points()
        self.start_rows = problem.initial_band * n + starts
        self.gamma = config.gamma

    def encode(self, point, band, t: int) -> np.ndarray:
        """Observations of (point, band) states after ``t`` moves."""
        coords = self.lattice.coords
        return self.env.obs_codec.encode(coords[point], coords[np.full(len(point), self.dest)],
                                         band, None, t, np.ones(len(point), dtype=bool))

    def q_values(self, net, obs) -> np.ndarray:
        import torch as th

        with th.no_grad():
            return net(th.as_tensor(np.asarray(obs, dtype=np.float32))).numpy().astype(float)

    def snapshot(self, model, rng: np.random.Generator) -> dict:
        import torch as th

        q = self.q_values(model.q_net, self.obs)
        qt = self.q_values(model.q_net_target, self.obs)
        with th.no_grad():
            greedy = model.q_net._predict(th.as_tensor(self.obs)).numpy()
        row: dict = {}
        # greedy paths from the start region on the initial band
        n = self.lattice.n_points
        rows = self.start_rows.copy()
        arrived = np.zeros(rows.size, dtype=bool)
        for t in range(self.problem.max_moves):
            if self.timed:  # the greedy action after t moves
                with th.no_grad():
                    act = model.q_net._predict(th.as_tensor(
                        self.encode(rows % n, rows // n, t))).numpy()
            else:
                act = greedy[rows]
            move, switch = self.problem.actions.decode(act)
            b = rows // n ^ switch.astype(int)
            p = self.lattice.next_point[rows % n, move]
            rows = np.where(arrived, rows, b * n + p)
            arrived |= p == self.dest
        row["greedy_arrival"] = float(arrived.mean())
        stuck = self.distance[rows[~arrived] % n]
        row["loop_distance"] = float(np.median(stuck)) if stuck.size else 0.0
        # near the destination
        near = self.near
        top2 = np.sort(q[near], axis=1)[:, -2:]
        row["gap_near"] = float((top2[:, 1] - top2[:, 0]).mean())
        best_star = self.q_star.max(axis=1)
        chosen_star = self.q_star[np.arange(len(greedy)), greedy]
        row["wrong_near"] = float((chosen_star[near] < best_star[near] - 1e-9).mean())
        row["wrong_start"] = float((chosen_star[self.start_rows]
                                    < best_star[self.start_rows] - 1e-9).mean())
        row["q_near"] = float(q[near].max(axis=1).mean())
        row["q_star_near"] = float(best_star[near].mean())
        row["q_error_near"] = float(np.abs(q[near].max(axis=1) - best_star[near]).mean())
        row["gap_star_near"] = self.gap_star_near
        sr = self.start_rows
        row["q_error_start"] = float(np.abs(q[sr].max(axis=1) - best_star[sr]).mean())
        row["q_bias_start"] = float((q[sr].max(axis=1) - best_star[sr]).mean())
        idx = np.arange(len(greedy))
        row["target_gap"] = float(np.abs(q[idx, greedy] - qt[idx, greedy])[sr].mean())
        # SB3 keeps target_update_interval in slot-steps and copies every interval // n_envs
        # calls
        calls = max(int(getattr(model, "target_update_interval", 1)) // model.n_envs, 1)
        row["target_age"] = float((model._n_calls % calls) * model.n_envs)
        row.update(self._replay(model, rng))
        return row

    def _replay(self, model, rng: np.random.Generator, n_max: int = 20_000) -> dict:
        buf = model.replay_buffer
        size = buf.buffer_size if buf.full else buf.pos
        out = {}
        if size == 0:
            return out
        t = rng.integers(size, size=min(n_max, size * buf.n_envs))
        e = rng.integers(buf.n_envs, size=t.size)
        obs = buf.observations[t, e].reshape(t.size, -1)
        nxt = buf.next_observations[t, e].reshape(t.size, -1)
        act = buf.actions[t, e].reshape(-1).astype(np.intp)
        rew = buf.rewards[t, e].reshape(-1)
        done = buf.dones[t, e].reshape(-1)
        timeout = buf.timeouts[t, e].reshape(-1) if getattr(buf, "handle_timeout_termination",
                                                            False) else np.zeros_like(done)
        q = self.q_values(model.q_net, obs)[np.arange(t.size), act]
        q_next = self.q_values(model.q_net, nxt)
        qt_next = self.q_values(model.q_net_target, nxt)
        boot = qt_next[np.arange(t.size), q_next.argmax(axis=1)]
        terminal = (done > 0) & (timeout == 0)
        delta = rew + (1.0 - terminal) * self.gamma * boot - q
        for name, mask in (("terminal", terminal), ("truncated", timeout > 0),
                           ("other", (done == 0))):
            out[f"td_{name}"] = float(delta[mask].mean()) if mask.any() else float("nan")
            out[f"td_abs_{name}"] = float(np.abs(delta[mask]).mean()) if mask.any() \
                else float("nan")
            out[f"n_{name}"] = float(mask.mean())
        pos = np.rint(obs[:, :3] / self.env.obs_codec._scale).astype(np.int64)
        dist = np.abs(pos - self.lattice.coords[self.dest]).sum(axis=1)
        out["replay_near"] = float((dist <= NEAR).mean())
        out["replay_distance"] = float(dist.mean())
        return out


def run(config, total: int, every: int, progress: bool = True) -> list[dict]:
    """Train ``config`` for ``total`` slot-steps, a :meth:`Diagnostics.snapshot` every
    ``every`` (and the greedy evaluation of :func:`multiuav.evaluation.
    evaluate_greedy_batched` on the config's evaluation seeds)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    from multiuav.evaluation import evaluate_greedy_batched
    from train.envs import env_kwargs, make_train_vec_env
    from train.model import build_model

    torch.set_num_threads(config.torch_threads)  # as train.run: two runs share two cores
    diag = Diagnostics(config)
    venv = make_train_vec_env(config)
    model = build_model(config, venv)
    rng = np.random.default_rng(12345)  # the replay sample: not the run's own generators
    seeds = range(config.eval_seed_base, config.eval_seed_base + config.n_eval_episodes)
    rows: list[dict] = []
    bar = tqdm(total=total, desc=config.name, unit="step", disable=not progress)

    class Snapshots(BaseCallback):
        next_at = every

        def _on_rollout_start(self) -> None:
            steps = self.model.num_timesteps
            bar.n = min(steps, total)
            bar.refresh()
            if steps >= self.next_at:
                self.next_at += every
                result = evaluate_greedy_batched(self.model, env_kwargs(config), seeds)
                row = {"timesteps": steps, "eval_arrival": result.arrival_rate,
                       "eval_failure_pct": result.failure_pct,
                       "exploration_rate": self.model.exploration_rate,
                       "updates": float(self.model._n_updates),
                       **diag.snapshot(self.model, rng)}
                rows.append(row)
                bar.set_postfix(arrival=f"{row['greedy_arrival']:.2f}",
                                gap=f"{row['gap_near']:.2f}")

        def _on_step(self) -> bool:
            return True

    model.learn(total, callback=Snapshots(), progress_bar=False)
    bar.close()
    venv.close()
    return rows


def figure(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([r["timesteps"] for r in rows]) / 1e3
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    ax = axes[0, 0]
    ax.plot(x, [r["greedy_arrival"] for r in rows], label="greedy paths arriving (start region)")
    ax.plot(x, [r["eval_arrival"] for r in rows], "--", label="evaluation arrival")
    ax.plot(x, [r["wrong_start"] for r in rows], ":", label="non-optimal greedy action (starts)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("arrival")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    ax.plot(x, [r["gap_near"] for r in rows], label="action gap of Q")
    ax.plot(x, [r["gap_star_near"] for r in rows], "--", label="action gap of Q*")
    ax.plot(x, [r["q_error_near"] for r in rows], label="|max Q − max Q*|")
    ax.plot(x, [r["wrong_near"] for r in rows], label="non-optimal greedy action (share)")
    ax.set_title(f"within {NEAR} steps of the destination")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(x, [r["q_near"] for r in rows], label="max Q near destination")
    ax.plot(x, [r["q_star_near"] for r in rows], "--", label="max Q* near destination")
    ax.plot(x, [r["q_error_start"] for r in rows], label="|max Q − max Q*| (starts)")
    ax.plot(x, [r["target_gap"] for r in rows], ":", label="|Q − Q_target| (starts)")
    ax.set_title("values")
    ax.set_xlabel("slot-steps (thousands)")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for name in ("terminal", "truncated", "other"):
        ax.plot(x, [r.get(f"td_{name}", np.nan) for r in rows], label=f"mean TD error, {name}")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set_title("replay TD errors (r + Q_target(s') − Q(s, a))")
    ax.set_xlabel("slot-steps (thousands)")
    ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def read_rows(folder: Path) -> list[dict]:
    """The rows of ``folder/diagnostics.csv`` (floats); a missing or unreadable file is a
    ValueError naming it."""
    from train.checkpoint import read_eval_csv  # any CSV of numbers with a header

    path = Path(folder) / "diagnostics.csv"
    if not path.is_file():
        raise ValueError(f"no diagnostics.csv in {folder}")
    try:
        rows = read_eval_csv(path)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path} is not a diagnostics table: {exc}") from None
    if not rows or "greedy_arrival" not in rows[0]:
        raise ValueError(f"{path} is not a diagnostics table (no greedy_arrival column)")
    return rows


def compare_figure(runs: dict[str, list[dict]], path: Path) -> None:
    """Several runs' curves in one figure: greedy arrival, the error of max Q near the
    destination (against the action gap of Q*) and over the start region."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), sharex=True)
    for name, rows in runs.items():
        x = np.array([r["timesteps"] for r in rows]) / 1e3
        line, = axes[0].plot(x, [r["greedy_arrival"] for r in rows], label=name)
        axes[1].plot(x, [r["q_error_near"] for r in rows], color=line.get_color())
        axes[2].plot(x, [r["q_error_start"] for r in rows], color=line.get_color())
    gap = next(iter(runs.values()))[0].get("gap_star_near")  # the task's, the same in each
    if gap is not None and np.isfinite(gap):
        axes[1].axhline(gap, color="black", ls="--", lw=1, label="mean action gap of Q*")
        axes[1].legend(fontsize=8)
    axes[1].set_yscale("log")
    axes[2].set_yscale("log")
    axes[0].set_title("greedy paths arriving (start region)")
    axes[1].set_title(f"|max Q − max Q*| within {NEAR} steps of the destination")
    axes[2].set_title("|max Q − max Q*| over the start region")
    for ax in axes:
        ax.set_xlabel("slot-steps (thousands)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


@cli_errors
def main(argv: Sequence[str] | None = None) -> int:
    from train.config import TrainConfig, parse_set

    parser = argparse.ArgumentParser(prog="python -m eval.ddqn_diagnostics",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="tiny_smart")
    parser.add_argument("--total", type=int, default=None,
                        help="slot-steps (default: the config's total_timesteps)")
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a config field (JSON value)")
    parser.add_argument("--out", default=None)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--compare", nargs="+", metavar="DIR",
                        help="train nothing: draw the curves of these diagnostics folders in "
                             "one figure (--out/comparison.png)")
    args = parser.parse_args(argv)
    if args.compare:
        try:
            runs = {Path(d).name: read_rows(Path(d)) for d in args.compare}
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        out = Path(args.out or "results/ddqn-diagnostics")
        out.mkdir(parents=True, exist_ok=True)
        compare_figure(runs, out / "comparison.png")
        print(f"written: {out / 'comparison.png'}")
        return 0
    config = TrainConfig.from_file(args.config)
    overrides = parse_set(args.set)
    if overrides:
        config = config.replace(**overrides)
    total = args.total or config.total_timesteps
    if total < 1 or args.every < 1:
        parser.error("--total and --every must be >= 1")
    rows = run(config, total, args.every, not args.no_progress)
    out = Path(args.out or f"results/ddqn-diagnostics/{config.name}")
    out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    lines = [",".join(keys)] + [",".join(f"{r.get(k, float('nan')):.6g}" for k in keys)
                                for r in rows]
    atomic_write_text(out / "diagnostics.csv", "\n".join(lines) + "\n")
    if rows:
        figure(rows, out / "diagnostics.png", f"{config.name}: Double DQN against the optimum")
    for r in rows:
        print(f"{int(r['timesteps']):>8} greedy arrival {r['greedy_arrival']:.2f} eval "
              f"{r['eval_arrival']:.2f} gap_near {r['gap_near']:.3f} wrong_near "
              f"{r['wrong_near']:.2f} q_err_start {r['q_error_start']:.2f} td trunc "
              f"{r.get('td_truncated', float('nan')):+.3f} term "
              f"{r.get('td_terminal', float('nan')):+.3f} other "
              f"{r.get('td_other', float('nan')):+.3f}")
    print(f"written: {out / 'diagnostics.csv'}, {out / 'diagnostics.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
