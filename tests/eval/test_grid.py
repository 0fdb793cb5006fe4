"""The grid runner: local processes and Ray give the serial results; retries; failures reported;
the cache recomputes nothing that is done and survives corruption."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from eval.grid import Cell, GridFailed, cell_key, run_grid

SEEDS = (0, 7, 30)


def _small_grid(tmp_path, with_training: bool = True) -> list[Cell]:
    cells = [Cell("eval.tasks:selfcheck_cell", {"seed": s, "band_policy": bp, "episodes": 2},
                  f"scripted {bp} {s}") for s in SEEDS for bp in ("blind", "optimal")]
    if with_training:
        from train.config import TrainConfig

        config = TrainConfig(name="grid-test", scenario="tiny", band_policy="smart",
                             threshold="T1", total_timesteps=400, learning_starts=100,
                             n_copies=2, eval_every=400, n_eval_episodes=2, seed=3,
                             net_arch=[16, 16])
        cells.append(Cell("eval.tasks:train_eval",
                          {"train": config.to_dict(), "method": "smart",
                           "evals": [{"name": "default", "seeds": [2_000_000, 3], "trace": 1}]},
                          "train tiny smart"))
    return cells


def _outputs(results) -> dict[str, bytes]:
    out = {}
    for r in results:
        assert r.ok, r.error
        for name in r.result["files"]:
            if name in ("episodes.csv", "steps.csv"):  # eval.csv holds wall times
                out[f"{r.cell.key}/{name}"] = (r.directory / name).read_bytes()
    return out


def test_local_processes_give_the_serial_results_and_cache_them(tmp_path, capsys):
    cells = _small_grid(tmp_path)
    serial = run_grid(cells, tmp_path / "serial", backend="serial", progress=False)
    local = run_grid(cells, tmp_path / "local", backend="local", workers=2, progress=False)
    assert [r.status for r in serial] == ["done"] * len(cells)
    assert [r.status for r in local] == ["done"] * len(cells)
    assert [r.cell for r in local] == cells  # results come back in grid order
    assert _outputs(serial) == _outputs(local)  # byte-identical records
    assert len(_outputs(serial)) == 2 * len(cells)
    again = run_grid(cells, tmp_path / "local", backend="local", workers=2, progress=False)
    assert [r.status for r in again] == ["cached"] * len(cells)
    assert _outputs(again) == _outputs(local)
    assert not (tmp_path / "local" / "work").exists() or not any(
        (tmp_path / "local" / "work").iterdir())  # scratch folders of finished cells are gone


@pytest.mark.parametrize("backend", ["serial", "local"])
def test_a_raising_cell_is_retried_once(tmp_path, backend, capsys):
    marker = tmp_path / "marker"
    cells = [Cell("eval.tasks:selfcheck_cell", {"fail_first": str(marker), "episodes": 1}, "flaky"),
             Cell("eval.tasks:selfcheck_cell", {"seed": 5, "episodes": 1}, "fine")]
    results = run_grid(cells, tmp_path / "cache", backend=backend, workers=2, progress=False)
    assert [r.status for r in results] == ["done", "done"]
    assert results[0].attempts == 2 and results[1].attempts == 1
    assert "flaky failed (attempt 1), retrying" in capsys.readouterr().err


def test_a_failing_cell_is_reported_not_dropped(tmp_path, capsys):
    cells = [Cell("eval.tasks:selfcheck_cell", {"always_fail": True}, "broken"),
             Cell("eval.tasks:selfcheck_cell", {"seed": 5, "episodes": 1}, "fine")]
    results = run_grid(cells, tmp_path / "cache", backend="local", workers=2, progress=False)
    assert [r.status for r in results] == ["failed", "done"]
    assert results[0].attempts == 2
    assert "selfcheck: deliberate failure" in results[0].error
    err = capsys.readouterr().err
    assert "1 of 2 cells FAILED" in err and "--- broken ---" in err
    assert "broken" in str(GridFailed([results[0]]))
    # Nothing is cached for the failed cell: the next run tries it again.
    assert not (tmp_path / "cache" / cells[0].key / "result.json").exists()


def test_a_dying_worker_is_retried(tmp_path):
    marker = tmp_path / "marker"
    cells = [Cell("eval.tasks:selfcheck_cell", {"crash_first": str(marker), "episodes": 1},
                  "crashes once"),
             Cell("eval.tasks:selfcheck_cell", {"seed": 9, "episodes": 1}, "fine")]
    results = run_grid(cells, tmp_path / "cache", backend="local", workers=2, progress=False)
    assert [r.status for r in results] == ["done", "done"]
    assert results[0].attempts == 2


def test_corrupt_cache_cell_is_recomputed(tmp_path, capsys):
    cells = _small_grid(tmp_path, with_training=False)[:1]
    first = run_grid(cells, tmp_path, backend="serial", progress=False)
    (first[0].directory / "result.json").write_text("{not json")
    again = run_grid(cells, tmp_path, backend="serial", progress=False)
    assert again[0].status == "done"
    assert "is corrupt" in capsys.readouterr().err
    (first[0].directory / "episodes.csv").unlink()
    assert run_grid(cells, tmp_path, backend="serial", progress=False)[0].status == "done"


def test_cached_files_that_do_not_match_their_records_are_recomputed(tmp_path, capsys):
    cells = [Cell("eval.tasks:selfcheck_cell", {"seed": 3, "episodes": 2}, "edited cell")]
    (first,) = run_grid(cells, tmp_path, backend="serial", progress=False)
    episodes = first.directory / "episodes.csv"
    good = episodes.read_bytes()
    records = json.loads((first.directory / "result.json").read_text())["file_records"]
    assert records["episodes.csv"]["size"] == len(good)
    lines = good.decode().splitlines(keepends=True)
    for damaged in ("".join(lines[:-1]), good.decode()[:-7]):  # a row removed; a torn line
        episodes.write_text(damaged)
        (again,) = run_grid(cells, tmp_path, backend="serial", progress=False)
        assert again.status == "done"  # recomputed, not "cached"
        assert "cache cell edited cell" in capsys.readouterr().err
        assert episodes.read_bytes() == good


def test_key_depends_on_function_and_spec():
    assert cell_key("a:b", {"x": 1}) == cell_key("a:b", {"x": 1})
    assert cell_key("a:b", {"x": 1}) != cell_key("a:b", {"x": 2})
    assert cell_key("a:b", {"x": 1}) != cell_key("a:c", {"x": 1})
    assert cell_key("a:b", {"x": 1, "y": 2}) == cell_key("a:b", {"y": 2, "x": 1})


def test_bad_grids_are_refused(tmp_path):
    cell = Cell("eval.grid:noop_cell", {"i": 1})
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        run_grid([cell], tmp_path, backend="dask")
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        run_grid([cell], tmp_path, workers=0)
    with pytest.raises(ValueError, match="retries must be"):
        run_grid([cell], tmp_path, retries=-1)
    with pytest.raises(ValueError, match="same cell twice"):
        run_grid([cell, Cell("eval.grid:noop_cell", {"i": 1})], tmp_path)
    with pytest.raises(ValueError, match="only meaningful with the ray backend"):
        run_grid([cell], tmp_path, address="ray://x:10001")
    with pytest.raises(ValueError, match="module:function"):
        Cell("noop", {})
    with pytest.raises(ValueError, match="not plain JSON"):
        Cell("eval.grid:noop_cell", {"x": object()})
    results = run_grid([Cell("eval.grid:missing_fn", {})], tmp_path, backend="serial",
                       retries=0, progress=False)
    assert results[0].status == "failed" and "cannot import cell function" in results[0].error


def test_result_json_records_what_produced_it(tmp_path):
    cell = Cell("eval.grid:noop_cell", {"i": 4}, "noop")
    (r,) = run_grid([cell], tmp_path, backend="serial", progress=False)
    saved = json.loads((r.directory / "result.json").read_text())
    assert saved["key"] == cell.key and saved["spec"] == {"i": 4} and saved["value"] == 4


def test_ray_backend_gives_the_same_results(tmp_path, capsys):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'multiuav[ray]')")
    cells = _small_grid(tmp_path)
    marker = tmp_path / "marker"
    flaky = Cell("eval.tasks:selfcheck_cell", {"fail_first": str(marker), "episodes": 1},
                 "flaky")
    serial = run_grid(cells, tmp_path / "serial", backend="serial", progress=False)
    on_ray = run_grid([*cells, flaky], tmp_path / "ray", backend="ray", workers=2,
                      progress=False)
    assert not ray.is_initialized()  # the runner shuts down the instance it started
    assert [r.status for r in on_ray] == ["done"] * (len(cells) + 1)
    assert on_ray[-1].attempts == 2
    assert _outputs(on_ray[:-1]) == _outputs(serial)


def test_a_retried_training_cell_resumes_from_its_checkpoint(tmp_path, monkeypatch, capsys):
    import train.run
    from train.config import TrainConfig

    config = TrainConfig(name="resume-test", scenario="tiny", band_policy="blind",
                         threshold="T1", total_timesteps=800, learning_starts=100, n_copies=2,
                         eval_every=400, n_eval_episodes=2, seed=1, net_arch=[16])
    cell = Cell("eval.tasks:train_eval", {"train": config.to_dict(), "method": "blind",
                                          "evals": [{"seeds": [2_000_000, 2]}]}, "resumable")
    real = train.run.evaluate_greedy_batched  # what the training loop evaluates with
    calls = []

    def flaky(*args, **kwargs):  # the first attempt dies after its first checkpoint
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(train.run, "evaluate_greedy_batched", flaky)
    (r,) = run_grid([cell], tmp_path, backend="serial", progress=False)
    assert r.status == "done" and r.attempts == 2
    rows = (r.directory / "eval.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in rows[1:]] == ["400", "800"]  # 400 kept, not redone
    assert len(calls) == 3  # eval at 400, failed eval at 800, eval at 800 after resuming


def test_a_cell_being_computed_elsewhere_is_refused(tmp_path):
    from eval.grid import execute_cell
    from multiuav.fileio import FileLock

    folder = tmp_path / "work" / "cell"
    folder.mkdir(parents=True)
    with FileLock(f"{folder}.lock"):
        out = execute_cell("eval.grid:noop_cell", {"i": 1}, str(folder))
    assert not out["ok"] and f"grid cell cell (folder {folder}) is in use by another process " \
        f"(pid {os.getpid()}" in out["error"]
    assert execute_cell("eval.grid:noop_cell", {"i": 1}, str(folder))["ok"]  # lock released


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux-only")
def test_workers_die_with_a_killed_driver(tmp_path):
    import signal
    import subprocess
    import time

    pid_file = tmp_path / "worker.pid"
    code = ("from eval.grid import Cell, run_grid\n"
            f"run_grid([Cell('eval.tasks:selfcheck_cell', {{'pid_file': {str(pid_file)!r}, "
            f"'sleep_s': 60}})], {str(tmp_path / 'cache')!r}, backend='local', workers=2, "
            "progress=False)\n")
    driver = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 60
        while not pid_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert pid_file.exists(), "the worker never started"
        time.sleep(0.2)
        worker = int(pid_file.read_text())
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                stat = Path(f"/proc/{worker}/stat").read_text()
                state = stat.rsplit(")", 1)[1].split()[0]
            except (FileNotFoundError, ProcessLookupError):
                break  # gone
            if state in ("Z", "X"):  # dead, waiting to be reaped by init
                break
            time.sleep(0.1)
        else:
            os.kill(worker, signal.SIGKILL)
            raise AssertionError("the worker outlived its killed driver")
    finally:
        if driver.poll() is None:
            driver.kill()


def test_eta_learns_per_cell_kind_and_ignores_cached_cells():
    from eval.grid import _Progress, cell_weight

    train = [Cell("eval.tasks:train_eval", {"train": {"total_timesteps": 1000 * (k + 1)}},
                  f"t{k}") for k in range(3)]
    scripted = [Cell("eval.tasks:scripted_eval", {"seed": k}, f"s{k}") for k in range(4)]
    cells = train + scripted
    assert [cell_weight(c) for c in cells] == [1000.0, 2000.0, 3000.0, 1.0, 1.0, 1.0, 1.0]
    # 5 cached cells elsewhere in the grid change nothing: only the cells to compute count.
    bar = _Progress(cells, range(len(cells)), cached=5, enabled=False, desc="t", workers=2)
    assert bar.eta_s() is None  # nothing finished yet: no rate to go by
    bar.started(0)
    bar.finished(0, "done", 10.0)  # 10 s per 1000 slot-steps
    # Left: trainings of 2000 and 3000 slot-steps (20 + 30 s) over 2 workers; the scripted
    # cells' kind is not timed yet, so they are counted apart, not guessed.
    assert bar.eta_s() == (pytest.approx((20 + 30) / 2), 4)
    bar.started(3)
    bar.finished(3, "done", 1.0)
    assert bar.eta_s() == (pytest.approx((20 + 30 + 3 * 1) / 2), 0)
    t0 = bar.started_at.setdefault(1, 0.0)
    bar.counts["running"] += 1
    assert bar.eta_s(now=t0 + 5.0) == (pytest.approx((15 + 30 + 3) / 2), 0)  # 5 s already run


def test_eta_guesses_a_kind_not_timed_yet_from_its_hint_scaled_by_the_machine():
    from eval.grid import _Progress

    train = [Cell("eval.tasks:train_eval", {"train": {"total_timesteps": 1000}, "k": k},
                  f"t{k}", hint_s=10.0) for k in range(2)]
    dyna = [Cell("eval.tasks:dyna_eval", {"dyna": {"measurements": 10}, "k": k}, f"d{k}",
                 hint_s=100.0) for k in range(2)]
    other = Cell("eval.tasks:scripted_eval", {"seed": 1}, "s")  # no hint: counted apart
    bar = _Progress([*train, *dyna, other], range(5), cached=0, enabled=False, desc="t",
                    workers=1)
    bar.started(0)
    bar.finished(0, "done", 30.0)  # three times its hint: a loaded machine
    assert bar.eta_s() == (pytest.approx(30.0 + 2 * 100.0 * 3.0), 1)


def test_one_cell_of_each_kind_runs_first(tmp_path, monkeypatch):
    cells = [Cell("eval.grid:noop_cell", {"i": i}, f"n{i}") for i in range(3)]
    cells += [Cell("eval.tasks:selfcheck_cell", {"seed": 0, "episodes": 1}, "s0")]
    order = []
    import eval.grid as grid

    real = grid.execute_cell

    def spy(fn, spec, work_dir):
        order.append(fn)
        return real(fn, spec, work_dir)

    monkeypatch.setattr(grid, "execute_cell", spy)
    run_grid(cells, tmp_path, backend="serial", progress=False)
    assert order[:2] == ["eval.grid:noop_cell", "eval.tasks:selfcheck_cell"]


def test_after_one_of_each_kind_the_longest_expected_cells_run_first(tmp_path, monkeypatch):
    import eval.grid as grid

    cells = [Cell("eval.grid:noop_cell", {"i": i}, f"n{i}", hint_s=float(h))
             for i, h in enumerate((1, 5, 2, 9))]
    order = []
    real = grid.execute_cell
    monkeypatch.setattr(grid, "execute_cell",
                        lambda fn, spec, work_dir: order.append(spec["i"]) or real(fn, spec,
                                                                                   work_dir))
    run_grid(cells, tmp_path, backend="serial", progress=False)
    assert order == [0, 3, 1, 2]  # the first of its kind, then 9 s, 5 s, 2 s
