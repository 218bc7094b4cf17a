"""Careless and hostile command lines (issue 20): each is refused in one line that names the field, a run
never starts on a misspelt option, a command writes only under its out=, a resumed run keeps its own
settings unless a change is allowed (and recorded), and Ctrl-C ends a command without a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from tbde.training.resume import resumed_settings

SMALL_EVAL = ["n_maps=1", "methods=[nearest_frontier]", "team_sizes=[2]", "comm_ranges_m=[5]", "runs=1",
              "map_size=40", "env.sensor_range_m=1.5", "workers=1", "progress=false"]


def run_cli(monkeypatch, module: str, *args: str) -> int:
    """A command in this process, as its console script runs it; its exit status (0: done)."""
    import importlib

    monkeypatch.setattr(sys, "argv", [module, *args])
    try:
        importlib.import_module(f"tbde.cli.{module}").main()
    except SystemExit as end:
        return int(end.code or 0)
    return 0


@pytest.mark.parametrize("name, override, valid", [
    ("train", "preset=smok", "smoke"), ("train", "preset=tiny", "cpu_small"), ("train", "model=tbd", "cnn"),
    ("eval", "protocol=papr", "paper"), ("eval", "method=neares", "nearest_frontier"),
])
def test_a_misspelt_option_is_an_error_listing_the_valid_names(compose_cfg, name, override, valid):
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match=rf"(?s)Could not find.*Available options.*{valid}"):
        compose_cfg(name, override)


@pytest.mark.parametrize("override", ["method=[1,-1]", "method=[]", "method=-1", "method=null",
                                      "preset=smok"])
def test_a_group_pick_that_is_no_name_is_refused_before_hydra(override):
    from tbde.cli.configs import check_group_picks
    from tbde.config import ConfigError

    group = override.split("=")[0]
    with pytest.raises(ConfigError, match=rf"^{group} must be one of \[.*'(nearest_frontier|smoke)'"):
        check_group_picks([override])  # Hydra itself crashed on the first two with a TypeError
    check_group_picks(["method=assignment", "preset=smoke", "env.comm_range_m=3"])


@pytest.mark.parametrize("name, override, field", [
    ("train", "seed=-1", "seed"), ("train", "eval.start_seed=-2", "eval.start_seed"),
    ("train", "train_maps.seed=-3", "train_maps.seed"), ("eval", "start_seed=-5", "start_seed"),
    ("eval", "map_seed=-1", "map_seed"), ("explore", "seed=-1", "seed"),
    ("sim", "start_seed=-5", "start_seed"),
])
def test_a_negative_seed_names_its_field(compose_cfg, name, override, field):
    with pytest.raises(ValueError, match=rf"^{field} must be an integer in 0"):
        compose_cfg(name, override)


@pytest.mark.slow
def test_a_command_writes_nothing_outside_out(tmp_path, monkeypatch, capsys):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    assert run_cli(monkeypatch, "evaluate", f"out={tmp_path / 'sweep'}", *SMALL_EVAL) == 0
    assert run_cli(monkeypatch, "explore", f"out={tmp_path / 'one'}", "map_size=40",
                   "env.sensor_range_m=1.5") == 0
    assert list(cwd.iterdir()) == []  # no runs/<command>/<date>/.hydra, no log
    assert not (tmp_path / "sweep" / ".hydra").exists() and (tmp_path / "sweep" / "results.csv").is_file()
    # without out=: one new run folder, holding only the sweep's own files
    assert run_cli(monkeypatch, "evaluate", *SMALL_EVAL) == 0
    (folder,) = (cwd / "runs" / "eval").iterdir()
    assert {p.name for p in folder.iterdir()} >= {"results.csv", "sweep.json", "table.md"}
    assert not {".hydra", "evaluate.log", ".lock"} & {p.name for p in folder.iterdir()}


@pytest.mark.parametrize("module, args, message", [
    ("evaluate", ["start_seed=-5"], "start_seed must be"),
    ("evaluate", ["methods=[tbde_net]", "checkpoint={tmp}"], "is a folder"),
    ("evaluate", ["methods=[nearest_frontier]", "checkpoint=tbde/checkpoints/tbde_candidates_bc.pt"],
     "checkpoint must be given with tbde_net among the methods"),  # it used to be ignored
    ("sim", ["methods=[nearest_frontier]", "checkpoint=tbde/checkpoints/tbde_candidates_bc.pt"],
     "checkpoint must be given with tbde_net among the methods"),
    ("explore", ["map_size=40000"], "needs about"),
    ("train", ["preset=smoke", "device=cuda:x"], "device must be"),
])
def test_a_refused_command_says_one_line_and_leaves_no_folder(tmp_path, monkeypatch, capsys, module, args,
                                                               message):
    out = tmp_path / "new" / "deeper"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert run_cli(monkeypatch, module, f"out={out}", *args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "Traceback" not in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "new").exists()


@pytest.mark.slow
def test_an_out_that_is_a_file_or_cannot_be_made_is_named(tmp_path, monkeypatch, capsys):
    afile = tmp_path / "a_file"
    afile.write_text("mine")
    assert run_cli(monkeypatch, "evaluate", f"out={afile}", *SMALL_EVAL) == 2
    assert "out=" in capsys.readouterr().err and afile.read_text() == "mine"
    assert run_cli(monkeypatch, "evaluate", f"out={afile / 'below'}", *SMALL_EVAL) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_workers_beyond_the_machine_are_capped_with_a_warning(capsys):
    from tbde.cli.command import capped_workers

    cpus = len(os.sched_getaffinity(0))
    assert capped_workers(cpus) == cpus and capsys.readouterr().err == ""
    assert capped_workers(cpus + 100) == cpus
    assert f"workers={cpus + 100} is more than the {cpus} CPUs" in capsys.readouterr().err


def test_a_world_too_large_for_memory_is_refused_with_the_figure(monkeypatch):
    from tbde.config import ConfigError
    from tbde.world import budget, random_map

    with pytest.raises(ConfigError, match=r"random_map\(size=40000\).*needs about [\d.]+ GiB.*available"):
        random_map(0, size=40000)  # refused before a byte of it is allocated
    from tbde.world import ExplorationWorld
    from tbde.world.config import WorldConfig

    with pytest.raises(ConfigError, match=r"over 10000000000000 ticks.*shorter env\.max_time_s"):
        ExplorationWorld(random_map(0, size=40), WorldConfig(max_time_s=1e12))  # its per-tick records
    monkeypatch.setattr(budget, "available_bytes", lambda: 2**20)
    with pytest.raises(ConfigError, match=r"needs about \d+ MiB of memory \(4 at once, one per worker\)"):
        budget.check_world_memory((200, 200), 3, copies=4)


@pytest.mark.slow
def test_a_second_training_on_one_folder_is_refused(tmp_path, tiny_cfg):
    from tbde.training.trainer import train

    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(  # a training running there: another process holds the folder
        [sys.executable, "-c", "import sys, time; from tbde.evaluation.store import claim_folder; "
         f"lock = claim_folder({str(out)!r}, 'tbde-train'); print('held', flush=True); time.sleep(120)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match=rf"being written by another tbde-train \(pid {holder.pid}\)"):
            train(tiny_cfg(out), out)
    finally:
        holder.kill()
        holder.wait()
    assert not (out / "train.csv").exists()


# ------------------------------------------------------------------------------------------ resume
SAVED = {"seed": 0, "resume": None, "out": "/runs/a", "progress": True, "allow_changes": [],
         "algo": {"name": "maddpg", "lr_actor": 1e-3, "tau": 0.01},
         "env": {"sensor_range_m": 3.0, "comm_range_m": 5.0}, "trainer": {"episodes": 100, "batch_size": 64}}


def _asked(**changes):
    import copy

    asked = copy.deepcopy(SAVED)
    asked.update(resume="/runs/a", out=None)
    for key, value in changes.items():
        section, leaf = key.split("__")
        asked[section][leaf] = value
    return asked


def test_resume_goes_on_with_the_runs_own_settings():
    # the command line's defaults differ from the run's (it used a preset): they are not changes
    defaults = _asked(algo__lr_actor=5e-4, env__sensor_range_m=12.0)
    run, changes = resumed_settings(SAVED, defaults, explicit=set(), allowed=[])
    assert run["algo"]["lr_actor"] == 1e-3 and run["env"]["sensor_range_m"] == 3.0 and changes == {}
    longer = _asked(trainer__episodes=400)  # the budget is free to change
    run, changes = resumed_settings(SAVED, longer, {"trainer.episodes"}, [])
    assert run["trainer"]["episodes"] == 400 and changes == {}


def test_resume_refuses_a_changed_setting_by_name_unless_allowed():
    asked = _asked(algo__lr_actor=1e-4, env__comm_range_m=8.0)
    explicit = {"algo.lr_actor", "env.comm_range_m"}
    with pytest.raises(ValueError, match=r"(?s)algo\.lr_actor: the run has 0\.001.*env\.comm_range_m.*"
                                         r"allow_changes=\[algo\.lr_actor,env\.comm_range_m\]"):
        resumed_settings(SAVED, asked, explicit, [])
    with pytest.raises(ValueError, match=r"env\.comm_range_m"):
        resumed_settings(SAVED, asked, explicit, ["algo.lr_actor"])
    run, changes = resumed_settings(SAVED, asked, explicit, ["algo", "env.comm_range_m"])
    assert changes == {"algo.lr_actor": [1e-3, 1e-4], "env.comm_range_m": [5.0, 8.0]}
    assert run["algo"]["lr_actor"] == 1e-4 and run["env"]["comm_range_m"] == 8.0
    with pytest.raises(ValueError, match="allow_changes: \\['algo.lr'\\] are not settings"):
        resumed_settings(SAVED, asked, explicit, ["algo.lr"])


@pytest.mark.slow
def test_a_resumed_run_keeps_its_settings_and_records_an_allowed_change(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    monkeypatch.chdir(tmp_path)
    small = ["trainer.episodes=2", "checkpoint.every_episodes=2", "eval.every_episodes=0"]
    assert run_cli(monkeypatch, "train", "preset=smoke", f"out={out}", *small) == 0
    first = yaml.safe_load((out / "config.yaml").read_text())
    # resume=<folder> alone: the run's own config (the smoke preset), not the paper-scale defaults
    assert run_cli(monkeypatch, "train", f"resume={out}", "trainer.episodes=3") == 0, capsys.readouterr().err
    assert yaml.safe_load((out / "config.yaml").read_text())["model"] == first["model"]
    capsys.readouterr()
    assert run_cli(monkeypatch, "train", f"resume={out}", "trainer.episodes=4", "algo.lr_actor=1e-4",
                   "env.sensor_range_m=2") == 2
    err = capsys.readouterr().err
    assert "algo.lr_actor: the run has 0.001" in err and "env.sensor_range_m: the run has 1.5" in err
    # a group picked again is a change too, even when it is the default one (algo=maddpg of a PPO run)
    assert run_cli(monkeypatch, "train", f"resume={out}", "trainer.episodes=4", "algo=ppo") == 2
    assert "algo.name: the run has 'maddpg', the command asks for 'ppo'" in capsys.readouterr().err
    assert run_cli(monkeypatch, "train", f"resume={out}", "trainer.episodes=4", "algo.lr_actor=1e-4",
                   "allow_changes=[algo.lr_actor]") == 0
    history = yaml.safe_load((out / "resumes.yaml").read_text())
    assert [h["episode"] for h in history] == [2, 3]
    assert history[1]["changes"] == {"algo.lr_actor": {"was": 0.001, "now": 0.0001}}
    assert yaml.safe_load((out / "config.yaml").read_text())["algo"]["lr_actor"] == 1e-4
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # nothing beside the run folder


@pytest.mark.slow
def test_ctrl_c_ends_a_sweep_in_one_line_and_it_resumes(tmp_path):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-c", "from tbde.cli.entry import evaluate; evaluate()", f"out={out}", "n_maps=12",
           "methods=[nearest_frontier]", "team_sizes=[2]", "comm_ranges_m=[5]", "runs=1", "map_size=64",
           "env.sensor_range_m=2", "workers=2", "progress=false"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,  # (a test runner may start us with SIGINT ignored)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:  # until the first episode is on disk
        results = out / "results.csv"
        if results.exists() and len(results.read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in a terminal: the whole foreground group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("tbde-eval: interrupted"), err
