"""Packaging: the wheel ships the library only, and it works without the checkout.

The wheel holds ``multiuav`` (envs, physics, scenarios, scripted policies); ``train/`` and
``eval/`` run from a checkout (README, "Packaging"). Missing extras give one line that names
the extra.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# The README's "Use" snippet, as a user would run it from any folder.
SNIPPET = textwrap.dedent("""
    import importlib.util, sys
    import multiuav
    assert multiuav.__file__.startswith(sys.argv[1]), multiuav.__file__
    assert importlib.util.find_spec("train") is None and importlib.util.find_spec("eval") is None
    env = multiuav.parallel_env("paper", n_uavs=4, band_policy="smart", threshold="T3")
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
    aec = multiuav.env("tiny", n_uavs=2)
    import gymnasium as gym
    single = gym.make("multiuav/SingleUAV-v1", scenario="tiny")
    print("ok", multiuav.__version__, sorted(infos["uav_0"])[:3])
""")


def _copy_sources(dest: Path) -> None:
    """The files a wheel build reads (train/ and eval/ too: the wheel must leave them out)."""
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, dest / name)
    for package in ("multiuav", "train", "eval"):
        shutil.copytree(ROOT / package, dest / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


@pytest.mark.slow
def test_wheel_ships_multiuav_only_and_runs_the_readme_snippet(tmp_path):
    src, wheels, target, work = (tmp_path / d for d in ("src", "wheels", "site", "work"))
    for d in (src, wheels, work):
        d.mkdir()
    _copy_sources(src)  # build from a copy: the checkout gets no build/ or egg-info
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--quiet", "-w", str(wheels), str(src)], check=True)
    (wheel,) = wheels.glob("multiuav-*.whl")
    top = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert {t for t in top if not t.endswith(".dist-info")} == {"multiuav"}, top

    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet",
                    "--target", str(target), str(wheel)], check=True)
    # -S: no site processing, so no editable-install finder (.pth) can reach the checkout;
    # the third-party packages come from this venv's site-packages, multiuav from the wheel.
    env = {"PATH": os.environ.get("PATH", ""), "MULTIUAV_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(target), sysconfig.get_paths()["purelib"]])}
    out = subprocess.run([sys.executable, "-S", "-c", SNIPPET, str(target)], cwd=work, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok ")


def test_train_from_the_checkout_lists_the_shipped_configs():
    out = subprocess.run([sys.executable, "-m", "train", "--list"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    names = out.stdout.split()
    assert "paper_smart_T3" in names and "tiny_smart" in names


def test_console_scripts_run_from_the_checkout_and_say_so_elsewhere(tmp_path):
    import tomllib

    from multiuav.cli import COMMANDS

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == set(COMMANDS)  # every console script is wired to a command
    for name, target in scripts.items():
        module, _, attr = target.partition(":")
        assert module == "multiuav.cli" and callable(getattr(importlib.import_module(module),
                                                             attr)), name
    code = ("import sys; from multiuav.cli import run; "
            "sys.exit(run(sys.argv[1], sys.argv[2:]))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    here = subprocess.run([sys.executable, "-c", code, "multiuav-train", "--list"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)
    assert here.returncode == 0 and "tiny_smart" in here.stdout, here.stderr
    helps = subprocess.run([sys.executable, "-c", code, "multiuav-dyna", "--help"], cwd=ROOT,
                           env=env, capture_output=True, text=True, timeout=60)
    assert helps.returncode == 0 and "--config" in helps.stdout
    # elsewhere: the package alone importable (as from the wheel), no checkout in the folder
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "multiuav").symlink_to(ROOT / "multiuav")
    isolated = code.replace("import sys;", f"import sys; sys.path[:0] = [{str(tmp_path / 'pkg')!r}"
                            f", *[p for p in {sys.path!r} if 'site-packages' in p]];")
    elsewhere = subprocess.run([sys.executable, "-I", "-S", "-c", isolated, "multiuav-train",
                                "--list"], cwd=tmp_path, capture_output=True, text=True,
                               timeout=60)
    assert elsewhere.returncode == 2, elsewhere.stderr
    assert "runs from a checkout of multiuav" in elsewhere.stderr


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, capsys):
    from multiuav import extras
    from multiuav.extras import MissingExtraError, require_extra
    from train.__main__ import main

    monkeypatch.setitem(extras.EXTRAS, "train", ("torch", "no_such_module_for_this_test"))
    assert main(["--config", "tiny_smart"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert "no_such_module_for_this_test" in err
    assert "install the train extra: pip install -e '.[train]'" in err
    with pytest.raises(MissingExtraError, match=r"install the train extra"):
        require_extra("train", "training")
    with pytest.raises(ValueError, match="unknown extra"):
        require_extra("gpu", "anything")
