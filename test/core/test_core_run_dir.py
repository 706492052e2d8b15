"""Every stop keeps its work: the run directory's resume-or-create, checkpoints and metrics
(dac_ros.run_dir) through the in-process trainer."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from dac_ros.run_dir import Run
from dac_ros.train_cli import main

TOY = ["--task", "point-reach", "--demos", "3", "--hidden", "16,16", "--disc-hidden", "16", "--start-steps", "50",
       "--eval-every", "100", "--dense-eval-until", "0", "--eval-episodes", "2", "--checkpoint-every", "100",
       "--no-progress"]


class Crash(Exception):
    """The process dies right after a checkpoint was written."""


def comparable(run_dir):
    rows = []
    for row in Run(run_dir).rows():
        rows.append({k: v for k, v in row.items() if k not in ("time", "path")})
    return rows


def test_a_run_resumed_after_a_crash_learns_exactly_what_an_uninterrupted_one_does(tmp_path, monkeypatch):
    straight, crashed = tmp_path / "straight", tmp_path / "crashed"
    assert main([*TOY, "--steps", "400", "--run-dir", str(straight)]) == 0

    real_save, saves = Run.save, []

    def save_then_crash(self, agent, extra=None):
        path = real_save(self, agent, extra)
        saves.append(agent.env_steps)
        if len(saves) == 2:
            raise Crash
        return path

    monkeypatch.setattr(Run, "save", save_then_crash)
    with pytest.raises(Crash):
        main([*TOY, "--steps", "400", "--run-dir", str(crashed)])
    monkeypatch.setattr(Run, "save", real_save)
    Run(crashed).log("episode", {"env_steps": 999})  # work after the checkpoint, lost with the crash
    assert 100 <= saves[-1] < 400
    assert main(["--resume", str(crashed), "--no-progress"]) == 0

    a = torch.load(straight / "checkpoints" / "latest.pt", weights_only=True)
    b = torch.load(crashed / "checkpoints" / "latest.pt", weights_only=True)
    assert a["counters"] == b["counters"]
    for name in ("actor", "critic", "discriminator"):
        for key in a[name]:
            assert torch.equal(a[name][key], b[name][key]), f"{name}.{key} differs after the resume"
    assert comparable(crashed) == comparable(straight)   # every evaluation and episode once, none extra


def test_sigterm_saves_a_checkpoint_and_exits_zero(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dac_ros.train_cli", *TOY, "--steps", "10000000",
                             "--checkpoint-every", "10000000", "--run-dir", str(run)],
                            stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if "run directory" in line:
            break
    metrics = run / "metrics.jsonl"
    while not (metrics.exists() and '"episode"' in metrics.read_text()):   # training is under way
        assert proc.poll() is None, "".join(seen)
        time.sleep(0.05)    # a poll, not a spin: the trainer needs the core on a loaded machine
    proc.send_signal(signal.SIGTERM)
    err = proc.stderr.read()
    assert proc.wait(timeout=600) == 0, err   # a guard against a hang only
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    steps = state["counters"]["env_steps"]
    assert steps > 0 and f"SIGTERM; checkpoint of {steps} env steps saved" in err
    last_episode = [r for r in Run(run).rows() if r["kind"] == "episode"][-1]
    assert steps >= last_episode["env_steps"]     # nothing that was logged is lost


def test_a_sigterm_whose_exception_a_library_swallows_still_stops_the_run(tmp_path, monkeypatch, capsys):
    """The handler raises at once; where that exception lands in code that drops it (a ``__del__``, a
    library's ``except Exception``), the next env step stops the run all the same. Otherwise the run
    would go on, and ignore every later signal."""
    from dac_ros.core.toy import PointReach

    real_step, steps = PointReach.step, [0]

    def step_then_signal_into_a_swallowing_except(self, action):
        steps[0] += 1
        if steps[0] == 300:
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1)          # the handler runs here, inside the try
            except Exception:  # noqa: BLE001 - the point of the test
                pass
        return real_step(self, action)

    monkeypatch.setattr(PointReach, "step", step_then_signal_into_a_swallowing_except)
    run = tmp_path / "run"
    assert main([*TOY, "--steps", "3000", "--checkpoint-every", "100000", "--run-dir", str(run)]) == 0
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert 0 < state["counters"]["env_steps"] < 3000      # stopped, long before its budget
    assert f"SIGTERM; checkpoint of {state['counters']['env_steps']} env steps saved" in capsys.readouterr().err


def test_resume_restores_the_best_so_far_and_reads_past_a_torn_last_line(tmp_path):
    run = tmp_path / "run"
    assert main([*TOY, "--steps", "200", "--run-dir", str(run)]) == 0
    best_before = torch.load(run / "checkpoints" / "best.pt", weights_only=True)["evaluation"]
    with (run / "metrics.jsonl").open("a") as f:
        f.write('{"kind": "eval", "env_st')                     # a crash while writing a line
    assert len(Run(run).evaluations()) == len([r for r in Run(run).rows() if r["kind"] == "eval"])
    assert main(["--resume", str(run), "--steps", "300", "--no-progress"]) == 0
    evaluations = Run(run).evaluations()
    assert [r["env_steps"] for r in evaluations] == sorted({r["env_steps"] for r in evaluations})  # each once
    best = torch.load(run / "checkpoints" / "best.pt", weights_only=True)["evaluation"]
    assert best["success_rate"] >= best_before["success_rate"]
    checkpoints = [r for r in Run(run).rows() if r["kind"] == "checkpoint"]
    latest = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert checkpoints[-1]["env_steps"] == latest["counters"]["env_steps"]


def test_user_errors_are_one_line_and_leave_no_run_folder(tmp_path, capsys):
    cases = {
        "resume of an empty folder": ["--resume", str(tmp_path)],
        "missing demonstrations": [*TOY, "--demo-source", str(tmp_path / "none.pt"), "--run-dir", str(tmp_path / "a")],
        "bad discount": [*TOY, "--gamma", "2", "--run-dir", str(tmp_path / "b")],
        "zero checkpoint interval": [*TOY, "--checkpoint-every", "0", "--run-dir", str(tmp_path / "c")],
        "unknown device": [*TOY, "--device", "tpu", "--run-dir", str(tmp_path / "d")],
        "bc off the cpu": [*TOY, "--algo", "bc", "--device", "cuda", "--run-dir", str(tmp_path / "e")],
    }
    if not torch.cuda.is_available():
        cases["cuda on a machine without it"] = [*TOY, "--device", "cuda", "--run-dir", str(tmp_path / "f")]
    for what, argv in cases.items():
        assert main(argv) == 1, what
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("dac_train: error: "), (what, err)
        assert "Traceback" not in err[0]
    assert not any((tmp_path / name).exists() for name in "abcdef")


class _Boom:
    def __reduce__(self):
        return (os.system, ("touch pwned",))


@pytest.mark.parametrize("damage", ["truncated", "pickled code", "not a checkpoint"])
def test_a_bad_checkpoint_is_refused_with_its_name(tmp_path, capsys, damage, monkeypatch):
    run = tmp_path / "run"
    assert main([*TOY, "--steps", "100", "--run-dir", str(run)]) == 0
    latest = run / "checkpoints" / "latest.pt"
    if damage == "truncated":
        latest.write_bytes(latest.read_bytes()[:5000])
    elif damage == "pickled code":
        torch.save({"format": 1, "payload": _Boom()}, latest)
    else:
        torch.save([1, 2, 3], latest)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["--resume", str(run), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("dac_train: error: ") and str(latest) in err and "\n" not in err
    assert not (tmp_path / "pwned").exists()
