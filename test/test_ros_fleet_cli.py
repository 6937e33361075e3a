"""``mats-ros fleet`` end to end: a run, an interrupted run, bad options (real processes, real DDS)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mats_ros.core.maps import load_map
from mats_ros.eval.runner import run_episode
from mats_ros.ros.dds import domain_id_for


def fleet_cmd(*args):
    return [sys.executable, "-m", "mats_ros.cli", "fleet", *args]


def processes_mentioning(text: str) -> list[int]:
    """Live processes whose command line contains ``text`` (our children name their workdir)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if text in cmdline and int(entry.name) != os.getpid():
                found.append(int(entry.name))
    return found


@pytest.fixture
def cleanup():
    procs = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def test_fleet_command_runs_an_episode_and_prints_the_final_throughput(tmp_path, cleanup):
    workdir = tmp_path / "run"
    cmd = fleet_cmd("--map", "random-12-10-0", "--robots", "6", "--steps", "24", "--seed", "4", "--deadline", "0",
                    "--processes", "2", "--domain-id", str(domain_id_for(161, os.getpid())),
                    "--workdir", str(workdir), "--json")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cleanup.append(proc)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    lines = out.splitlines()
    summary = json.loads(next(line for line in lines if line.startswith("{")))
    reference = run_episode(load_map("random-12-10-0"), 6, 4, "greedy", 24)
    assert summary["final"] and summary["step"] == 24 and summary["robots"] == 6
    assert summary["goals_reached"] == reference.goals_reached
    assert lines[-1].startswith(f"final throughput: {reference.throughput:.4f} goals/step")
    assert any(line.startswith("step ") and "throughput" in line for line in lines)
    assert (workdir / "trajectory.json").exists() and (workdir / "world.log").exists()
    assert processes_mentioning(str(workdir)) == []


def test_sigterm_stops_every_process_the_fleet_command_started(tmp_path, cleanup):
    workdir = tmp_path / "run"
    cmd = fleet_cmd("--map", "random-12-10-0", "--robots", "4", "--steps", "100000", "--deadline", "0",
                    "--processes", "2", "--domain-id", str(domain_id_for(201, os.getpid())), "--workdir", str(workdir))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cleanup.append(proc)
    guard = threading.Timer(90, proc.kill)  # readline below must not hang the suite
    guard.start()
    request_cleanup = guard.cancel
    first = proc.stdout.readline()
    assert first.startswith("fleet: 4 robots"), first
    progress = proc.stdout.readline()  # the first step's progress line: the fleet is running
    assert progress.startswith("step "), progress
    assert len(set(processes_mentioning(str(workdir))) - {proc.pid}) == 3  # world + 2 planner processes
    request_cleanup()
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    deadline = time.monotonic() + 10
    while processes_mentioning(str(workdir)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_mentioning(str(workdir)) == []


@pytest.mark.parametrize("args, message", [
    (["--map", "warehouse", "--robots", "0"], "robots"),
    (["--map", "no-such-map"], "unknown map 'no-such-map'"),
    (["--map", "random-8-0-0", "--robots", "4", "--processes", "5"], "processes"),
    (["--map", "warehouse", "--planner-config", "[1]"], "planner_config"),
    (["--map", "warehouse", "--domain-id", "300"], "--domain-id"),
])
def test_bad_options_fail_fast_naming_the_option(args, message, cleanup):
    proc = subprocess.run(fleet_cmd(*args), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert message in proc.stderr
