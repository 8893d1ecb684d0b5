"""What a new user runs (issue 12): every subcommand as a command in a subprocess, the README's snippets and commands.

The ``hybridnav`` command is the installed console script next to this Python
(``<venv>/bin/hybridnav``), run in a fresh folder, as a user runs it: its
``sys.path`` starts at the script's folder, not at the repository.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from PIL import Image

from eval import protocol as protocols
from eval.store import Store
from hybridnav import cli

ROOT = Path(__file__).resolve().parent.parent
DUMMIES = ROOT / "tests" / "eval"  # dummy_planners.py
BIN = Path(sys.executable).parent
HYBRIDNAV = str(BIN / "hybridnav") if (BIN / "hybridnav").exists() else shutil.which("hybridnav")
TINY_PROTOCOL = """
name = "tiny"
base_seed = 7
timeout = 8.0
planners = ["reference"]
[[cells]]
label = "a"
scenario = "random"
task = "navigation"
episodes = 3
params = { n_pedestrians = 3 }
[[cells]]
label = "b"
scenario = "crowd"
task = "guiding"
episodes = 3
params = { n_pedestrians = 3 }
"""


def run(*args: str, cwd: Path, pythonpath: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``hybridnav <args>`` in ``cwd``, as a user runs it (``pythonpath``: an extra importable folder)."""
    assert HYBRIDNAV, "the hybridnav console script is not installed"
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [HYBRIDNAV, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )


def shell(command: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """A README command line, verbatim, in a shell whose PATH starts with this environment's bin folder."""
    env = os.environ | {"PATH": os.pathsep.join([str(BIN), os.environ.get("PATH", "")])}
    return subprocess.run(
        command, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )


def readme_blocks(language: str) -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


# ------------------------------------------------------------------ every subcommand, in a subprocess
def test_planners_command_lists_the_planners(tmp_path: Path):
    done = run("planners", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert {"reference", "mpc", "ompl+<local>", "sdrl-complete"} <= set(done.stdout.split())


def test_every_option_has_help_and_every_help_runs(tmp_path: Path):
    """Item 7: help text on every option of every subcommand; `--help` works in a subprocess."""
    parser = cli.build_parser()
    subcommands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(subcommands) == {
        "render",
        "train",
        "demonstrate",
        "ship",
        "planners",
        "benchmark",
        "train-gate",
        "ship-gate",
    }
    for name, sub in subcommands.items():
        for action in sub._actions:
            assert action.help, f"hybridnav {name} {action.option_strings}: no help text"
        done = run(name, "--help", cwd=tmp_path)
        assert done.returncode == 0 and "usage: hybridnav" in done.stdout, done.stderr


def test_render_runs_the_episode_to_its_end_with_a_titled_frame(tmp_path: Path):
    """Item 6: no step limit by default: the episode runs to its outcome; the title names planner, task, outcome."""
    done = run("render", "--scenario", "random", "--pedestrians", "0", "--seed", "3", "--out", "e.gif", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "success" in done.stdout and "(robot reached the goal)" in done.stdout
    steps = int(re.search(r"(\d+) steps", done.stdout).group(1))
    assert 300 < steps < 1800  # beyond the old 300-step stop, before the 180 s limit
    with Image.open(tmp_path / "e.gif") as im:
        assert im.n_frames <= cli.MAX_GIF_FRAMES + 1


def test_a_60_s_gif_stays_under_2_mb(tmp_path: Path):
    """Item 6: a 60 s episode (600 steps) with a full crowd as a GIF of at most 2 MB."""
    argv = ["render", "--scenario", "crowd", "--crowd-behaviour", "attentive", "--steps", "600", "--fixed"]
    done = run(*argv, "--planner", "dummy_planners:Still", "--out", "long.gif", cwd=tmp_path, pythonpath=DUMMIES)
    assert done.returncode == 0, done.stderr
    assert "600 steps (60.0 s), timeout" in done.stdout
    size = (tmp_path / "long.gif").stat().st_size
    assert 100_000 < size <= 2_000_000, size
    with Image.open(tmp_path / "long.gif") as im:
        assert im.n_frames <= cli.MAX_GIF_FRAMES + 1


def test_train_command_with_its_progress_bar(tmp_path: Path):
    """Items 1 and 11: `hybridnav train` with SB3's progress bar on (needs rich), its new options, TensorBoard logs."""
    from hybridnav.agents.config import TrainConfig

    argv = ["train", "--steps", "256", "--n-envs", "2", "--n-steps", "64", "--batch-size", "64", "--max-time", "5"]
    argv += ["--eval-every", "128", "--eval-episodes", "5", "--scenarios", "crowd", "--tasks", "navigation,guiding"]
    argv += ["--reward", "{ lost = -4.0, progress_still = -0.06 }"]
    done = run(*argv, "--out", "run", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "trained complete for 256 steps" in done.stdout
    out = tmp_path / "run"
    config = json.loads((out / "config.json").read_text())
    assert config["scenarios"] == ["crowd"] and config["tasks"] == ["navigation", "guiding"]
    assert config["eval_every"] == 128 and config["steps"] == 256
    assert config["reward"] == {**TrainConfig().reward, "lost": -4.0, "progress_still": -0.06}  # on top of the default
    with (out / "eval.csv").open() as f:
        evaluations = list(csv.DictReader(f))
    assert [int(r["steps"]) for r in evaluations] == [128, 256]
    # Evaluated on the held-out conditions of the run's tasks: the navigation cells and guiding, no following.
    rates = {key for key in evaluations[0] if key.startswith("success_")}
    assert rates == {f"success_{c}" for c in ("random", "crowd", "running", "indoor", "guiding-random")}
    assert list((out / "logs").glob("events.out.tfevents.*")), "no TensorBoard log"
    again = run(*argv, "--out", "run", "--no-progress", "--fresh", cwd=tmp_path)
    assert again.returncode == 0 and "━" not in again.stdout + again.stderr, again.stderr


def test_train_command_names_the_option_of_a_bad_value(tmp_path: Path):
    done = run("train", "--tasks", "cooking", cwd=tmp_path)
    assert done.returncode == 2 and "--tasks" in done.stderr and "navigation" in done.stderr
    done = run("train", "--batch-size", "0", cwd=tmp_path)
    assert done.returncode == 2 and "argument --batch-size: TrainConfig.batch_size=0" in done.stderr
    for table, said in (
        ("{ lost = 1.0 }", "RewardConfig.lost=1.0 is invalid; allowed: a finite number <= 0"),
        ("{ lots = -1.0 }", "RewardConfig has no setting 'lots'; allowed: ['goal', "),
        ("lost = -1.0", "'lost = -1.0' is invalid (Invalid value"),
    ):
        done = run("train", "--reward", table, cwd=tmp_path)
        assert done.returncode == 2 and f"argument --reward: {said}" in done.stderr, done.stderr


def test_train_defaults_and_choices_have_one_source():
    """Item 7: the CLI's defaults and choices are TrainConfig's, VARIANTS and NETWORKS; the weights README agrees."""
    from hybridnav.agents.config import NETWORKS, TrainConfig
    from hybridnav.agents.observation import VARIANTS

    args = cli.build_parser().parse_args(["train"])
    config = TrainConfig()
    for name in ("agent", "steps", "seed", "n_envs", "workers", "network", "eval_every", "scenarios", "tasks"):
        assert getattr(args, name) == getattr(config, name), name
    train = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices["train"]
    choices = {a.dest: a.choices for a in train._actions}
    assert list(choices["agent"]) == list(VARIANTS) and list(choices["network"]) == list(NETWORKS)
    weights_readme = (ROOT / "hybridnav" / "agents" / "weights" / "README.md").read_text()
    assert f"{config.steps:,} environment steps" in weights_readme
    assert "--steps" not in weights_readme.split("```bash")[1].split("```")[0]


# ------------------------------------------------------------------ benchmark → report → reproduce → render --from
@pytest.fixture(scope="module")
def benchmark_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    """`hybridnav benchmark` of a tiny protocol with a plain and a configured planner, 2 episodes per cell."""
    home = tmp_path_factory.mktemp("bench")
    (home / "tiny.toml").write_text(TINY_PROTOCOL)
    planners = 'reference,{ name = "reference", label = "ref-slow", turn_gain = 0.5 }'
    done = run("benchmark", "--protocol", "tiny.toml", "--planners", planners, "--episodes", "2", "--out", "r1",
               "--workers", "2", "--no-progress", cwd=home)  # fmt: skip
    return home, done


def test_benchmark_labels_configured_planners_everywhere(benchmark_run):
    """Item 5: the label names the planner in keys, rows, the report and the figures."""
    home, done = benchmark_run
    assert done.returncode == 0, done.stderr
    with Store.open(home / "r1") as store:
        rows = store.rows()
        stored = store.meta()["protocol"]
    assert {r["planner"] for r in rows} == {"reference", "ref-slow"} and len(rows) == 2 * 2 * 2
    assert "ref-slow|a|0" in {r["key"] for r in rows}
    assert {"name": "reference", "label": "ref-slow", "turn_gain": 0.5} in stored["configured"]
    # the settings reached the workers: another gain, another path
    by_key = {r["key"]: r for r in rows}
    assert by_key["ref-slow|a|0"]["path_length"] != by_key["reference|a|0"]["path_length"]
    report = (home / "r1" / "report.md").read_text()
    assert "| ref-slow |" in report


def test_report_reproduces_the_run(benchmark_run):
    """Item 2: the report's command, run as it is written (but into a new folder), runs the same episodes."""
    home, done = benchmark_run
    assert done.returncode == 0, done.stderr
    report = (home / "r1" / "report.md").read_text()
    command = report.split("## How to reproduce")[1].split("```")[1].strip()
    words = shlex.split(command)
    assert words[:2] == ["hybridnav", "benchmark"] and "--episodes" in words and "--planners" in words
    assert words[words.index("--out") + 1] == "r1"
    # Into the same folder: nothing new to run.
    same = shell(command + " --no-progress", cwd=home)
    assert same.returncode == 0 and "0 run now" in same.stdout, same.stderr
    words[words.index("--out") + 1] = "r2"
    again = shell(shlex.join(words) + " --no-progress", cwd=home)
    assert again.returncode == 0, again.stderr
    with Store.open(home / "r1") as first, Store.open(home / "r2") as second:
        columns = ("key", "outcome", "steps", "path_length")
        assert [[r[c] for c in columns] for r in first.rows()] == [[r[c] for c in columns] for r in second.rows()]


def test_render_a_stored_episode(benchmark_run):
    """Item 6: `hybridnav render --from <run> --key <key>` draws the stored trajectory."""
    home, done = benchmark_run
    assert done.returncode == 0, done.stderr
    drawn = run("render", "--from", "r1", "--key", "ref-slow|b|1", "--out", "stored.gif", cwd=home)
    assert drawn.returncode == 0, drawn.stderr
    with Store.open(home / "r1") as store:
        steps = next(r["steps"] for r in store.rows() if r["key"] == "ref-slow|b|1")
    assert f"{steps} steps" in drawn.stdout
    n = steps + 1  # the start and every step
    stride = -(-n // cli.MAX_GIF_FRAMES)
    with Image.open(home / "stored.gif") as im:
        assert im.n_frames == len(set(range(0, n, stride)) | {n - 1})
    wrong = run("render", "--from", "r1", "--key", "nope|a|0", cwd=home)
    assert wrong.returncode == 2 and "argument --key" in wrong.stderr and "ref-slow|a|0" in wrong.stderr
    mixed = run("render", "--from", "r1", "--key", "ref-slow|b|1", "--seed", "4", cwd=home)
    assert mixed.returncode == 2 and "--seed cannot be combined" in mixed.stderr


def test_benchmark_refuses_an_unknown_setting_before_running(tmp_path: Path):
    """Items 5 and 8: a misspelled setting names the planner and lists the valid settings; nothing runs."""
    (tmp_path / "tiny.toml").write_text(TINY_PROTOCOL)
    planners = '{ name = "reference", label = "ref-x", turn_gian = 0.5 }'
    done = run("benchmark", "--protocol", "tiny.toml", "--planners", planners, "--out", "r", cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "argument --planners" in done.stderr and "'turn_gian' is unknown" in done.stderr
    assert "turn_gain" in done.stderr and not (tmp_path / "r").exists()


# ------------------------------------------------------------------ planners of the user's own
STRAIGHT = '''
from hybridnav.planners import ReferencePlanner


class Straight(ReferencePlanner):
    """The reference planner under another name."""
'''


def test_module_class_from_the_current_folder(tmp_path: Path):
    """Item 4: `--planners my_planners:Straight` with my_planners.py in the current folder, workers included."""
    (tmp_path / "my_planners.py").write_text(STRAIGHT)
    (tmp_path / "tiny.toml").write_text(TINY_PROTOCOL)
    argv = ["benchmark", "--protocol", "tiny.toml", "--episodes", "1", "--workers", "2", "--no-progress"]
    done = run(*argv, "--planners", "my_planners:Straight", "--out", "r", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with Store.open(tmp_path / "r") as store:
        rows = store.rows()
    assert {r["planner"] for r in rows} == {"my_planners:Straight"} and all(r["outcome"] != "error" for r in rows)


REGISTERING_SCRIPT = """
import sys
from pathlib import Path

from eval.runner import run_protocol
from hybridnav.planners import ReferencePlanner, register_planner


class Straight(ReferencePlanner):
    pass


if __name__ == "__main__":
    register_planner("straight", {factory})
    summary = run_protocol(sys.argv[1], sys.argv[2], planners=["straight"], episodes=1, workers=2, progress=False)
    print("planners", summary.planners, "errors", summary.errors)
"""


def test_a_planner_registered_in_a_script_reaches_the_workers(tmp_path: Path):
    """Item 4: register_planner in the user's script, then run_protocol with spawned workers."""
    (tmp_path / "tiny.toml").write_text(TINY_PROTOCOL)
    script = tmp_path / "bench.py"
    script.write_text(REGISTERING_SCRIPT.format(factory="Straight"))
    done = subprocess.run(
        [sys.executable, str(script), "tiny.toml", "r"], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert "planners ['straight'] errors 0" in done.stdout
    with Store.open(tmp_path / "r") as store:
        assert {r["planner"] for r in store.rows()} == {"straight"}


@pytest.mark.parametrize(
    ("how", "factory", "words"),
    [
        ("stdin", "Straight", "interactive session"),  # python - < script: no file a worker could import
        ("file", "lambda: Straight()", "cannot be sent to worker processes"),
    ],
)
def test_a_registered_planner_workers_cannot_load_is_refused_early(tmp_path: Path, how: str, factory: str, words: str):
    (tmp_path / "tiny.toml").write_text(TINY_PROTOCOL)
    code = REGISTERING_SCRIPT.format(factory=factory)
    if how == "stdin":
        argv, stdin = [sys.executable, "-", "tiny.toml", "r"], code
    else:
        (tmp_path / "bench.py").write_text(code)
        argv, stdin = [sys.executable, "bench.py", "tiny.toml", "r"], None
    done = subprocess.run(argv, input=stdin, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1 and "ValueError" in done.stderr
    assert words in done.stderr and "top level of a module" in done.stderr and "module:ClassName" in done.stderr
    assert not (tmp_path / "r").exists()  # refused before the store was made


# ------------------------------------------------------------------ protocols with planner settings
def test_protocol_planner_tables_validate_and_keep_plain_hashes(tmp_path: Path):
    """Item 5: tables need a label, a label is not a planner's name; plain protocols keep their hashes and keys."""
    assert {name: protocols.load(name).hash for name in protocols.BUILTIN_PROTOCOLS} == {
        # The hashes before planner settings existed, with the metric list of today (the per-type intrusion
        # columns and collision_into_standing: the metric names are part of a protocol's hash); agents: with its
        # indoor cell (the agents issue); quick: with its recorded cell; real: the recorded and fitted cells.
        "quick": "e5d07159d46c6a67",
        "paper": "3cff3d7a7015a174",
        "agents": "7aad2338b1c74bc1",
        "real": "c6e5cd839381c62a",
    }
    text = TINY_PROTOCOL.replace(
        'planners = ["reference"]', 'planners = [{ name = "reference", label = "ref-h", turn_gain = 2.0 }, "reference"]'
    )
    path = tmp_path / "p.toml"
    path.write_text(text + '\n[[cells]]\nlabel = "c"\nscenario = "random"\ntask = "navigation"\nepisodes = 1\n'
                    'planners = ["ref-h"]\n')  # fmt: skip
    p = protocols.load(path)
    assert p.planners == ("ref-h", "reference") and p.cells[-1].planners == ("ref-h",)
    assert p.definition("ref-h").make().turn_gain == 2.0 and p.definition("reference").settings == {}
    assert [s.key for s in protocols.expand(p, episodes=1)][:2] == ["ref-h|a|0", "reference|a|0"]
    path.write_text(path.read_text().replace("2.0", "3.0"))
    # A label's settings are what a resume checks, label by label (eval.store.Store.create), not the hash:
    # a run may grow by a table as by a plain name (issue 34, row 7).
    assert protocols.load(path).hash == p.hash
    for table, words in [
        ('{ name = "reference", turn_gain = 2.0 }', ["label", "turn_gain"]),
        ('{ name = "reference", label = "mpc", turn_gain = 2.0 }', ["label", "not the name of a planner"]),
        ('{ name = "refrence", label = "x" }', ["name", "'reference'"]),
        ('{ label = "x" }', ["name", "needs one"]),
    ]:
        path.write_text(TINY_PROTOCOL.replace('planners = ["reference"]', f"planners = [{table}]"))
        with pytest.raises(ValueError) as info:
            protocols.load(path)
        assert str(path) in str(info.value) and all(w in str(info.value) for w in words), str(info.value)


def test_planners_text_round_trip():
    ipopt = {"name": "ompl+mpc", "label": "ompl+mpc-ipopt", "waypoint_distance": 2.0, "local": {"solver": "ipopt"}}
    h12 = {"name": "mpc", "label": "mpc-h12", "horizon": 12, "tracker": {"dropout": 0.1}}
    real = {"name": "sdrl+mpc", "label": "hybrid@real", "agent": "sdrl-complete@real"}  # a fourth-generation agent
    entries = ["mpc", h12, "ompl+mpc", ipopt, "ompl+sdrl-complete@real", real]
    text = protocols.planners_text(entries)
    assert protocols.parse_planners_text(text) == entries
    proto, labels = protocols.add_planners(protocols.load("quick"), protocols.parse_planners_text(text))
    assert labels == ("mpc", "mpc-h12", "ompl+mpc", "ompl+mpc-ipopt", "ompl+sdrl-complete@real", "hybrid@real")
    made = proto.definition("ompl+mpc-ipopt").make()  # the composition's settings, and its local planner's
    assert made.settings.waypoint_distance == 2.0 and made.local.config.solver == "ipopt"
    with pytest.raises(ValueError, match="not a TOML inline table"):
        protocols.parse_planners_text("{ name = mpc }")


# ------------------------------------------------------------------ misspelled settings
@pytest.mark.parametrize(
    ("make", "valid"),
    [
        ("from baselines.mpc import MPCPlanner; MPCPlanner(horizon_steps=3)", "horizon"),
        ("from baselines.mpc import MPCPlanner; MPCPlanner(tracker={'dropot': 0.1})", "dropout"),
        ("from baselines.ompl.planner import OMPLPlanner; OMPLPlanner(waypoint_distanse=1.0)", "waypoint_distance"),
        (
            "from hybridnav.planners import make_planner; make_planner('ompl+reference', waypoint_distanse=1.0)",
            "waypoint_distance",
        ),
        ("from hybridnav.planners import ReferencePlanner; ReferencePlanner(turn_gian=1.0)", "turn_gain"),
        ("from hybridnav.agents.policy import SDRLPlanner; SDRLPlanner(determinstic=False)", "deterministic"),
        ("from baselines.raw_drl import RawDRLPlanner; RawDRLPlanner(determinstic=False)", "deterministic"),
        ("from hybridnav.planners import make_planner; make_planner('sdrl-safe', determinstic=False)", "deterministic"),
    ],
)
def test_a_misspelled_setting_lists_the_valid_ones(make: str, valid: str):
    """Item 8: every shipped planner's constructor names the unknown setting and lists the valid ones."""
    from hybridnav.settings import SettingError

    module, _, call = make.partition("; ")
    namespace: dict = {}
    exec(module, namespace)
    with pytest.raises(SettingError) as info:
        eval(call, namespace)
    message = str(info.value)
    assert "is unknown; allowed:" in message and repr(valid) in message


# ------------------------------------------------------------------ the README
@pytest.mark.parametrize("index", range(len(readme_blocks("python"))))
def test_readme_python_snippets_run_and_print_what_they_say(index: int, tmp_path: Path):
    """Each snippet runs; a line commented ``# prints: X`` prints a line starting with X (in the snippet's order)."""
    code = textwrap.dedent(readme_blocks("python")[index])
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    claimed = re.findall(r"# prints: (\S+)", code)
    printed = [line.split()[0] for line in done.stdout.splitlines() if line.strip()]
    if claimed:
        assert printed[-len(claimed) :] == claimed, (claimed, done.stdout)


def readme_commands() -> list[tuple[str, str]]:
    """The `hybridnav ...` lines of the README's bash blocks (the setup block's commands are the test run itself),
    each with its comment (``# success``: the outcome it claims; other comments are notes)."""
    lines = [[*line.split("  #", 1), ""] for block in readme_blocks("bash") for line in block.splitlines()]
    return [(line.strip(), claim.strip()) for line, claim, *_ in lines if line.startswith("hybridnav ")]


def readme_planner_module() -> str:
    """``my_planners.py`` as the README says to save it: its planner snippet's class ``Straight``, with the imports."""
    snippet = next(block for block in readme_blocks("python") if "class Straight" in block)
    return snippet.split("\nregister_planner(")[0] + "\n"


def test_readme_commands_work_verbatim(tmp_path: Path):
    """Every `hybridnav` command of the README, in order, in a fresh folder (they build on each other) that holds
    the README's ``my_planners.py``; a command commented ``# success`` prints that outcome."""
    commands = readme_commands()
    assert len(commands) >= 4
    assert any("my_planners:Straight" in command for command, _ in commands)
    (tmp_path / "my_planners.py").write_text(readme_planner_module())
    for command, claim in commands:
        done = shell(command, cwd=tmp_path)
        assert done.returncode == 0, f"{command}\n{done.stderr[-3000:]}"
        if claim == "success":  # render's summary: '... on <map>: <steps> (<time>), <outcome> (<why>); ...'
            assert f"), {claim} (" in done.stdout, (command, done.stdout[-500:])
    every = [row for row in (ROOT / "README.md").read_text().splitlines() if row.startswith("| `hybridnav ")]
    for row in every:  # the command table: each subcommand's options exist
        words = shlex.split(row.split("`")[1].replace("\\|", "|"))
        options = [w.strip("[]") for w in words if w.strip("[]").startswith("--")]
        sub = cli.build_parser()._subparsers._group_actions[0].choices[words[1]]
        known = {o for a in sub._actions for o in a.option_strings}
        assert set(options) <= known, (row, set(options) - known)


def quickstart_main_job() -> str:
    """The main job of the README's quickstart: its first command after ``./scripts/setup &&``."""
    first = readme_blocks("bash")[0]
    line = next(x for x in first.splitlines() if "hybridnav benchmark" in x)
    return line.split("&&", 1)[1].strip().removeprefix(".venv/bin/")


def check_quick_run(folder: Path, episodes: int | None) -> None:
    import csv

    from eval import protocol as protocols

    (run,) = list((folder / "runs").glob("*_quick"))
    rows = list(csv.DictReader((run / "episodes.csv").open()))
    quick = protocols.load("quick")
    assert sorted(r["key"] for r in rows) == sorted(s.key for s in protocols.expand(quick, episodes=episodes))
    assert {r["planner"] for r in rows} == set(quick.all_planners)
    assert all(r["outcome"] != "error" for r in rows), [r["reason"] for r in rows if r["outcome"] == "error"]
    assert (run / "report.md").exists()


def test_the_quickstart_main_job_runs_every_planner_of_the_quick_protocol(tmp_path: Path):
    """The README's main job, one episode per cell (every planner and cell of the quick protocol, 2 workers)."""
    command = quickstart_main_job()
    assert command == "hybridnav benchmark"
    done = shell(f"{command} --episodes 1 --no-progress", cwd=tmp_path, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    check_quick_run(tmp_path, episodes=1)


@pytest.mark.slow
def test_the_quickstart_main_job_verbatim(tmp_path: Path):
    done = shell(quickstart_main_job(), cwd=tmp_path, timeout=3600)
    assert done.returncode == 0, done.stderr[-3000:]
    check_quick_run(tmp_path, episodes=None)


# ------------------------------------------------------------------ the docs
def test_docs_exist_and_docstrings_cite_them():
    """Item 10: docs/design.md and docs/metrics.md (generated from METRICS) exist; no file cites a missing doc."""
    from eval.metrics import METRICS, metrics_markdown

    assert (ROOT / "docs" / "metrics.md").read_text() == metrics_markdown()
    assert all(f"`{name}`" in metrics_markdown() for name in METRICS)
    design = (ROOT / "docs" / "design.md").read_text()
    for section in ("Architecture", "The world", "Tasks and flags", "Observation", "metrics", "crowd.md"):
        assert section in design, section
    for folder in ("hybridnav", "baselines", "eval"):
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text()
            assert "DESIGN.md" not in text and "STYLE.md" not in text, path
            for cited in re.findall(r"docs/[\w.]+\.md", text):
                assert cited == "docs/crowd.md" or (ROOT / cited).is_file(), (path, cited)
