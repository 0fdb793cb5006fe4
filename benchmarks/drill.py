"""The reliability drill: kill, race and corrupt the project's run folders and caches, and count
what survives.

    python benchmarks/drill.py                 # about 3 minutes on 2 cores
    python benchmarks/drill.py --kills 12 --json drill.json

Everything runs as real processes in a temporary folder (``--work`` keeps it):

* **kills**: ``python -m train`` killed with SIGKILL at each checkpoint fault point
  (``MULTIUAV_CHECKPOINT_FAULT``) and at ``--kills`` random moments, then ``--resume``; the
  model-based learners (``train.dyna``, ``train.cu``) killed at random moments, then started
  again under the same name. Each finished run is compared with an uninterrupted one by
  ``python -m train.compare`` and by the sha256 of ``model.zip`` (bitwise identical).
* **races**: two trainings of one name at once (one must be refused, the other finish intact);
  two grids on one cache at once (both must finish, with the same cells).
* **corruption**: a damaged checkpoint, radio-map cache, optimum cache, grid cell record, run
  manifest, config, meta and scenario file, each one must be caught (recomputed, skipped or
  refused with a message naming the file) and nothing finished may be lost.

It prints one line per fault and a summary: faults injected, survived, data lost, resumes
bitwise identical. Exit status 1 if any fault was not survived.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRAIN = {"name": "short", "scenario": "tiny", "total_timesteps": 3000, "learning_starts": 200,
         "eval_every": 500, "n_eval_episodes": 2, "n_copies": 2, "buffer_size": 2000}
DYNA = ["--config", "dyna/tiny_smart", "--set", "measurements=20000"]
CU = ["--config", "cu/tiny_smart_n3", "--set", "measurements=6000", "--set", "eval_every=3000"]
FAULT_POINTS = ("begin", "files", "manifest", "rename", "published", "end")


class Drill:
    def __init__(self, work: Path, seed: int) -> None:
        self.work = work
        self.rng = random.Random(seed)
        self.rows: list[dict] = []
        self.env = {**os.environ, "PYTHONPATH": str(ROOT), "MULTIUAV_CACHE_DIR":
                    str(work / "cache")}
        self.env.pop("MULTIUAV_CHECKPOINT_FAULT", None)

    # ------------------------------------------------------------------ helpers
    def run(self, *args: str, env: dict | None = None, timeout: float = 600):
        return subprocess.run([sys.executable, *args], cwd=self.work, env=env or self.env,
                              capture_output=True, text=True, timeout=timeout)

    def start(self, *args: str, env: dict | None = None) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, *args], cwd=self.work, env=env or self.env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def record(self, kind: str, fault: str, survived: bool, lost: bool = False,
               identical: bool | None = None, detail: str = "") -> None:
        row = {"kind": kind, "fault": fault, "survived": bool(survived), "data_lost": lost,
               "bitwise_identical": identical, "detail": detail}
        self.rows.append(row)
        mark = "ok  " if survived and not lost else "FAIL"
        same = "" if identical is None else (" identical" if identical else " DIFFERENT")
        print(f"{mark} {kind:<10} {fault:<44}{same} {detail}", flush=True)

    def compare(self, a: Path, b: Path) -> bool:
        return self.run("-m", "train.compare", str(a), str(b)).returncode == 0

    @staticmethod
    def sha(path: Path) -> str:
        return hashlib.sha256(path.read_bytes()).hexdigest()

    def train_args(self, runs: Path, name: str = "short") -> list[str]:
        path = self.work / f"{name}.json"
        path.write_text(json.dumps({**TRAIN, "name": name}))
        return ["-m", "train", "--config", str(path), "--runs-dir", str(runs), "--no-progress"]

    # ------------------------------------------------------------------ kills
    def kills(self, n_random: int) -> None:
        reference = self.work / "reference"
        started = time.perf_counter()
        assert self.run(*self.train_args(reference)).returncode == 0
        wall = time.perf_counter() - started
        ref = reference / "short"
        faults = [("point", p) for p in FAULT_POINTS] + [("time", None)] * n_random
        for i, (how, point) in enumerate(faults):
            runs = self.work / f"kill-{i}"
            args = self.train_args(runs)
            if how == "point":
                env = {**self.env, "MULTIUAV_CHECKPOINT_FAULT": f"{point}@2"}
                killed = self.run(*args, env=env).returncode == -signal.SIGKILL
                label = f"train SIGKILL at checkpoint {point}@2"
            else:
                delay = self.rng.uniform(0.3, 0.75 * wall)
                proc = self.start(*args)
                time.sleep(delay)
                killed = proc.poll() is None
                proc.kill()
                proc.wait()
                label = f"train SIGKILL after {delay:.1f} s"
            done = self.run(*args, "--resume")
            ok = done.returncode == 0
            identical = ok and self.compare(ref, runs / "short") and \
                self.sha(ref / "model.zip") == self.sha(runs / "short" / "model.zip")
            self.record("kill", label, ok, lost=not ok, identical=identical,
                        detail="" if killed else "(finished before the kill)")
        for name, module, args in (("dyna_tiny_smart", "train.dyna", DYNA),
                                   ("cu_tiny_smart_n3", "train.cu", CU)):
            base = self.work / f"ref-{module}"
            started = time.perf_counter()
            assert self.run("-m", module, *args, "--runs-dir", str(base),
                            "--no-progress").returncode == 0
            wall = time.perf_counter() - started
            for k in range(2):
                runs = self.work / f"kill-{module}-{k}"
                delay = self.rng.uniform(0.5, 0.9 * wall)
                proc = self.start("-m", module, *args, "--runs-dir", str(runs), "--no-progress")
                time.sleep(delay)
                killed = proc.poll() is None
                proc.kill()
                proc.wait()
                again = self.run("-m", module, *args, "--runs-dir", str(runs), "--no-progress")
                # a run that finished before the kill is refused, never trained over
                ok = again.returncode == 0 if killed else (
                    again.returncode == 2 and "finished run" in again.stderr)
                identical = self.compare(base / name, runs / name) and \
                    self.sha(base / name / "model.zip") == self.sha(runs / name / "model.zip")
                self.record("kill", f"{module} SIGKILL after {delay:.1f} s, restarted", ok,
                            lost=not identical, identical=identical,
                            detail="" if killed else "(finished before the kill: refused)")

    # ------------------------------------------------------------------ races
    def races(self) -> None:
        runs = self.work / "race"
        args = self.train_args(runs)
        procs = [self.start(*args) for _ in range(2)]
        codes = sorted(p.wait() for p in procs)
        errs = " ".join(p.stderr.read() for p in procs)
        fin = self.run("-m", "eval.against_optimum", str(runs / "short"), "--episodes", "2")
        self.record("race", "two trainings of one name at once",
                    codes == [0, 2] and "in use by another process" in errs
                    and fin.returncode == 0, detail=f"exit codes {codes}")
        caches = self.work / "grid-cache"
        grid = ["-m", "eval.grid", "--cells", "8", "--workers", "1", "--cache", str(caches)]
        procs = [self.start(*grid) for _ in range(2)]
        codes = [p.wait() for p in procs]
        cells = len(list(caches.glob("*/result.json")))
        self.record("race", "two grids on one cache at once", codes == [0, 0] and cells == 8,
                    detail=f"exit codes {codes}, {cells} cells cached")

    # ------------------------------------------------------------------ corruption
    def corruption(self) -> None:
        ref = self.work / "reference" / "short"
        runs = self.work / "corrupt"

        def fresh() -> Path:
            shutil.rmtree(runs, ignore_errors=True)
            shutil.copytree(ref.parent, runs)
            return runs / "short"

        run = fresh()  # the newest checkpoint's replay buffer damaged: the one before is used
        (newest,) = sorted((run / "checkpoints").iterdir())[-1:]
        (newest / "replay_buffer.pkl").write_bytes(b"damaged")
        (run / "manifest.json").unlink()
        out = self.run(*self.train_args(runs), "--resume")
        self.record("corrupt", "newest checkpoint damaged, then --resume",
                    out.returncode == 0 and "unusable" in out.stderr
                    and self.compare(ref, run), identical=self.compare(ref, run))
        for name, text in (("config.json", "x"), ("meta.json", "{"), ("scenario.json", "{\"a")):
            run = fresh()
            (run / name).write_text(text)
            out = self.run(*self.train_args(runs), "--resume")
            self.record("corrupt", f"unreadable {name}, then --resume",
                        out.returncode == 2 and name in out.stderr
                        and (run / name).read_text() == text)
        run = fresh()
        (run / "manifest.json").unlink()
        out = self.run("-m", "eval.against_optimum", str(run), "--episodes", "2")
        self.record("corrupt", "manifest removed, then eval.against_optimum",
                    out.returncode == 2 and "has not finished" in out.stderr)
        run = fresh()
        with open(run / "model.zip", "ab") as fh:
            fh.write(b"edited")
        out = self.run("-m", "eval.against_optimum", str(run), "--episodes", "2")
        self.record("corrupt", "model.zip edited after the run finished",
                    out.returncode == 2 and "changed" in out.stderr)

        cache = self.work / "cache"
        probe = ("import warnings, multiuav; from multiuav.physics.radiomap import "
                 "get_radio_map; warnings.simplefilter('always');"
                 "m = get_radio_map(multiuav.get_scenario('tiny')); print(float(m.rsrp_dbm.max()))")
        before = self.run("-c", probe).stdout.strip()
        (path,) = sorted(cache.glob("radiomap-*.npz"))[:1]
        self._edit_npz(path, "rsrp_dbm", lambda a: a + 30.0)
        out = self.run("-c", probe)
        self.record("corrupt", "radio-map cache: RSRP raised by 30 dB",
                    out.stdout.strip() == before and "content digest" in out.stderr)
        probe = ("import warnings, multiuav; from multiuav.optimum import solve;"
                 "warnings.simplefilter('always');"
                 "print(float(solve(multiuav.get_scenario('tiny'), 'smart').value.sum()))")
        before = self.run("-c", probe).stdout.strip()
        path = next(p for p in cache.glob("optimum-*.npz") if not p.name.endswith("costs.npz"))
        self._edit_npz(path, "value", lambda a: a * 0.5)
        out = self.run("-c", probe)
        self.record("corrupt", "optimum cache: values halved",
                    out.stdout.strip() == before and "content digest" in out.stderr)
        path.write_bytes(path.read_bytes()[:200])
        out = self.run("-W", "error::ResourceWarning", "-c", probe)
        self.record("corrupt", "optimum cache truncated",
                    out.returncode == 0 and out.stdout.strip() == before
                    and "ResourceWarning" not in out.stderr)

        caches = self.work / "grid-cache"
        grid = ["-m", "eval.grid", "--cells", "8", "--workers", "1", "--cache", str(caches)]
        cell = sorted(caches.glob("*/result.json"))[0]
        record = json.loads(cell.read_text())
        cell.write_text(json.dumps({**record, "files": 5}))
        out = self.run(*grid)
        self.record("corrupt", "grid cell record with \"files\": 5",
                    out.returncode == 0 and out.stderr.count("is corrupt") == 1)

    @staticmethod
    def _edit_npz(path: Path, name: str, change) -> None:
        """Apply ``change`` to array ``name`` and write the file back as a valid ``.npz``."""
        import numpy as np

        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        arrays[name] = change(arrays[name]).astype(arrays[name].dtype)
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)

    # ------------------------------------------------------------------ file system
    def file_system(self) -> None:
        blocker = self.work / "a-file"
        blocker.write_text("")
        out = self.run(*self.train_args(blocker / "runs"))
        self.record("fs", "--runs-dir below a file (not a directory)",
                    out.returncode == 2 and out.stderr.startswith("error: ")
                    and "Traceback" not in out.stderr, detail=out.stderr.strip()[:60])

    def summary(self) -> dict:
        rows = self.rows
        resumes = [r for r in rows if r["bitwise_identical"] is not None]
        return {"faults_injected": len(rows),
                "survived": sum(r["survived"] and not r["data_lost"] for r in rows),
                "data_lost": sum(r["data_lost"] for r in rows),
                "resumes": len(resumes),
                "bitwise_identical_resumes": sum(bool(r["bitwise_identical"]) for r in resumes),
                "rows": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kills", type=int, default=6, help="random-time kills of train")
    parser.add_argument("--seed", type=int, default=0, help="seeds the kill times")
    parser.add_argument("--work", default=None, help="folder to work in (kept)")
    parser.add_argument("--json", default=None, help="write the rows and the summary here")
    args = parser.parse_args(argv)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="multiuav-drill-"))
    work.mkdir(parents=True, exist_ok=True)
    drill = Drill(work, args.seed)
    started = time.perf_counter()
    try:
        drill.kills(args.kills)
        drill.races()
        drill.corruption()
        drill.file_system()
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    out = drill.summary()
    out["wall_s"] = round(time.perf_counter() - started, 1)
    print(f"\nfaults injected {out['faults_injected']}, survived {out['survived']}, data lost "
          f"{out['data_lost']}, resumes bitwise identical {out['bitwise_identical_resumes']} of "
          f"{out['resumes']} ({out['wall_s']} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0 if out["survived"] == out["faults_injected"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
