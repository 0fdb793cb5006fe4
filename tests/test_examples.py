"""Every script in examples/ runs as written (small settings: a tiny scenario, few steps)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"

CASES = {
    "band_rule.py": ["--episodes", "100"],
    "benchmarl_mappo.py": ["--task", "tiny", "--frames", "1200", "--frames-per-batch", "600",
                           "--num-envs", "10", "--eval-episodes", "4"],
    "custom_city.py": ["--write", "my_city.csv"],
    "multi_uav_scripted.py": ["--scenario", "tiny", "--n-uavs", "3"],
    "own_training_loop.py": ["--episodes", "30", "--eval-episodes", "3"],
    "render_flight.py": ["--scenario", "tiny", "--seed", "0", "--out", "flight.png"],
    "rllib_ppo.py": ["--scenario", "tiny", "--n-uavs", "2", "--iterations", "2", "--batch",
                     "400", "--env-runners", "0"],
    "torchrl_ippo.py": ["--scenario", "tiny", "--n-uavs", "2", "--num-envs", "8",
                        "--frames-per-batch", "800", "--iterations", "2", "--minibatch", "200"],
}


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, str(EXAMPLES / name), *CASES[name]], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    if name == "custom_city.py":
        assert (tmp_path / "my_city.csv").is_file()
        assert [line.split(":")[0].strip() for line in lines[1:]] == ["sub6", "mmwave"]
        los = [float(line.split("serving DU on ")[1].split(" %")[0]) for line in lines[1:]]
        assert min(los) < 100  # the custom buildings do block some links
    elif name == "band_rule.py":  # flown and exact failures of the new rule's optimum agree
        flown, exact = (float(lines[-1].split(": ")[1].split(" %")[i].split(", ")[-1])
                        for i in (0, 1))
        assert abs(flown - exact) < 1.0 and lines[-1].endswith("exact arrival 1.000")
    elif name == "render_flight.py":  # the env's frame, written as a PNG
        assert (tmp_path / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert lines[-1].startswith("flight.png: ")
    elif name == "benchmarl_mappo.py":  # trained 2 iterations, then flew the greedy policy
        assert lines[-1].startswith("mappo on tiny: 1200 frames")
        assert "greedy policy on 4 episodes" in lines[-1]
    elif name == "rllib_ppo.py":  # two PPO iterations with the shared policy
        assert [line.split(":")[0] for line in lines if line.startswith("iteration")] == [
            "iteration 1", "iteration 2"]
        assert "800 env steps" in lines[-1]
    elif name == "torchrl_ippo.py":
        its = [line for line in lines if line.startswith("iteration")]
        assert len(its) == 2 and "failures" in its[-1] and "UAVs finished" in its[-1]
    elif name == "multi_uav_scripted.py":
        assert [line.split(":")[0] for line in lines] == ["uav_0", "uav_1", "uav_2"]
    else:
        assert lines[-1].startswith("greedy policy on 3 evaluation episodes")
