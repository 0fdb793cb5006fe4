"""The training entry point: config validation, run folder, checkpoints, resume, policies."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from multiuav.evaluation import evaluate_greedy, evaluate_greedy_batched
from multiuav.policies.scripted import ShortestPathPolicy
from train.__main__ import main
from train.config import TrainConfig
from train.envs import env_kwargs, make_env_fn
from train.policy import RandomPolicy, TrainedPolicy
from train.run import train

QUICK = {"scenario": "tiny", "total_timesteps": 3_000, "learning_starts": 500,
         "eval_every": 1_000, "n_eval_episodes": 3, "n_copies": 2, "buffer_size": 5_000}


def quick(name="quick", **extra) -> TrainConfig:
    return TrainConfig(name=name, **{**QUICK, **extra})


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"total_timesteps": 0}, "total_timesteps must be an integer >= 1"),
        ({"gamma": 1.5}, r"gamma must be in \(0, 1\]"),
        ({"learning_rate": 0}, "learning_rate"),
        ({"exploration_final_eps": 2}, "exploration_final_eps"),
        ({"net_arch": []}, "net_arch"),
        ({"eval_seed_base": 2**32}, "below 2\\*\\*32"),
        ({"progress_shaping": -1.0}, "progress_shaping"),
    ],
)
def test_bad_config_values(changes, match):
    with pytest.raises(ValueError, match=match):
        quick(**changes)


def test_unknown_config_field_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="unknown train config field 'lr'"):
        TrainConfig.from_dict({"lr": 1e-3})
    with pytest.raises(ValueError, match="no train config"):
        TrainConfig.from_file(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        TrainConfig.from_file(bad)


def test_every_shipped_config_loads():
    from train.config import CONFIG_DIR

    names = sorted(p.stem for p in CONFIG_DIR.glob("*.json"))
    paper = [n for n in names if n.startswith("paper_") and n[-2:] in ("T1", "T2", "T3")]
    assert len(paper) == 9  # smart / blind / optimal × T1 / T2 / T3
    fleets = [n for n in names if n.startswith("paper_smart_n")]
    assert sorted(int(n.rsplit("n", 1)[1]) for n in fleets) == [1, 2, 4, 8, 16]
    for name in names:
        config = TrainConfig.from_file(name)
        assert config.name == name
        make_env_fn(config)()  # the scenario and its overrides are valid


def test_run_folder_resume_and_policy(tmp_path):
    config = quick()
    run_dir = train(config, runs_dir=tmp_path, progress=False)
    for name in ("config.json", "scenario.json", "meta.json", "model.zip", "best_model.zip",
                 "eval.csv", "progress.csv"):
        assert (run_dir / name).is_file(), name
    latest = sorted((run_dir / "checkpoints").iterdir())[-1]
    assert latest.name == f"{3000:012d}"
    for name in ("model.zip", "replay_buffer.pkl", "state.pkl", "eval.csv", "best_model.zip",
                 "manifest.json"):
        assert (latest / name).is_file(), name
    assert list(run_dir.glob("events.out.tfevents.*"))
    meta = json.loads((run_dir / "meta.json").read_text())
    assert {"multiuav", "git_commit", "torch", "stable_baselines3"} <= set(meta)
    rows = list(csv.DictReader((run_dir / "eval.csv").open()))
    assert [int(float(r["timesteps"])) for r in rows] == [1000, 2000, 3000]
    progress_header = (run_dir / "progress.csv").read_text().splitlines()[0]
    for column in ("eval/arrival_rate", "eval/failure_pct", "rollout/exploration_rate",
                   "train/loss"):
        assert column in progress_header
    assert not list(run_dir.rglob("*.tmp-*"))

    # an existing run is never overwritten; resuming needs the same config
    with pytest.raises(ValueError, match="already holds a run"):
        train(config, runs_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"config\.json differs.*learning_rate"):
        train(config.replace(learning_rate=1e-3), runs_dir=tmp_path, resume=True,
              progress=False)
    longer = config.replace(total_timesteps=5_000)
    (run_dir / "config.json").write_text(json.dumps(longer.to_dict()))
    train(longer, runs_dir=tmp_path, resume=True, progress=False)
    rows = list(csv.DictReader((run_dir / "eval.csv").open()))
    assert [int(float(r["timesteps"])) for r in rows] == [1000, 2000, 3000, 4000, 5000]

    policy = TrainedPolicy.load(run_dir)  # the final model.zip
    assert TrainedPolicy.load(run_dir, checkpoint="best").model is not None
    with pytest.raises(ValueError, match="checkpoint must be 'final' or 'best'"):
        TrainedPolicy.load(run_dir, checkpoint="last")
    env = make_env_fn(config)()
    obs, _ = env.reset(seed=0)
    actions, state = policy.predict(obs["uav_0"][None])
    assert state is None and actions.shape == (1,)
    again, _ = policy.model.predict(obs["uav_0"][None], deterministic=True)
    assert np.array_equal(actions, again)


def test_cli(tmp_path, capsys):
    code = main(["--config", "tiny_smart", "--runs-dir", str(tmp_path), "--name", "cli",
                 "--no-progress", "--set", "total_timesteps=1200", "--set", "eval_every=600",
                 "--set", "n_eval_episodes=2", "--set", "learning_starts=200"])
    assert code == 0 and (tmp_path / "cli" / "model.zip").is_file()
    assert main(["--config", "nope", "--runs-dir", str(tmp_path)]) == 2
    assert "no train config" in capsys.readouterr().err
    assert main(["--list"]) == 0
    listed = capsys.readouterr().out
    assert "  tiny_smart" in listed and "  dyna/paper_smart_T3" in listed  # every learner
    assert "  cu/paper_smart_n4" in listed and "python -m train.dyna" in listed


def test_a_bare_train_command_prints_its_usage_instead_of_training(tmp_path, capsys,
                                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "usage:" in err and "name a config" in err
    assert not (tmp_path / "runs").exists()  # nothing started


def test_evaluate_greedy_counts_every_agent_episode():
    env_fn = make_env_fn(quick(n_uavs=2))
    result = evaluate_greedy(RandomPolicy(12, seed=0), env_fn, range(3))
    assert result.n_agent_episodes == 6
    assert 0 <= result.arrival_rate <= 1 and 0 <= result.failure_pct <= 100


class _ObsHashPolicy:
    """A deterministic function of the observation that wanders (never arrives)."""

    def __init__(self, n_actions: int) -> None:
        self.n = n_actions

    def predict(self, obs, deterministic=True):
        return (np.abs(obs).sum(axis=1) * 997).astype(np.int64) % self.n, None


@pytest.mark.parametrize("n_uavs,band_policy", [(1, "smart"), (2, "blind"), (3, "optimal")])
def test_batched_greedy_evaluation_equals_the_episode_by_episode_one(n_uavs, band_policy):
    config = quick(n_uavs=n_uavs, band_policy=band_policy)
    env = make_env_fn(config)()
    seeds = range(100, 112)
    policies = [_ObsHashPolicy(env.action_space(env.possible_agents[0]).n),
                ShortestPathPolicy(env.scenario, env.obs_codec.features)]
    for policy in policies:  # episodes of one length (truncated) and of many (arrived)
        one = evaluate_greedy(policy, make_env_fn(config), seeds)
        batched = evaluate_greedy_batched(policy, env_kwargs(config), seeds)
        assert batched.n_agent_episodes == one.n_agent_episodes == 12 * n_uavs
        for key, value in one.as_dict().items():
            assert batched.as_dict()[key] == pytest.approx(value, rel=1e-12), key
    assert evaluate_greedy(policies[1], make_env_fn(config), seeds).arrival_rate > 0.5
    with pytest.raises(ValueError, match="no seeds"):
        evaluate_greedy_batched(policies[1], env_kwargs(config), [])


def test_learning_curve_plot(tmp_path):
    from train.plot import main as plot_main
    from train.plot import plot_learning_curves, read_eval

    run = tmp_path / "r"
    run.mkdir()
    (run / "eval.csv").write_text("timesteps,arrival_rate,failure_pct\n1000,0.1,40\n2000,0.5,30\n")
    fig = plot_learning_curves({"r": read_eval(run)})
    for ax in fig.axes:
        assert ax.get_title() and ax.get_xlabel() and ax.get_ylabel()
        assert ax.get_legend() is not None
    out = tmp_path / "c.png"
    assert plot_main([str(run), "--out", str(out)]) == 0 and out.stat().st_size > 1000
    assert plot_main([str(tmp_path / "missing")]) == 2


def test_eval_csv_of_runs_before_the_mean_steps_rename_still_reads(tmp_path):
    from train.checkpoint import read_eval_csv, write_eval_csv
    from train.rundir import EVAL_FIELDS

    old = tmp_path / "eval.csv"
    old.write_text("timesteps,arrival_rate,failure_pct,switches,mission_steps,episode_return,"
                   "n_agent_episodes,wall_s,exploration_rate\n100,0.5,10,2,40,-30,4,1.5,0.1\n")
    rows = read_eval_csv(old)
    assert rows[0]["mean_steps"] == 40.0 and "mission_steps" not in rows[0]
    write_eval_csv(tmp_path / "new.csv", rows, EVAL_FIELDS)
    assert (tmp_path / "new.csv").read_text().splitlines()[0] == ",".join(EVAL_FIELDS)
