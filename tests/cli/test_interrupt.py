"""Ctrl-C in a long job: one line saying what was kept and how to resume, no traceback."""

import json
import signal
import subprocess
import sys
import time

import pytest


def _start(cmd):
    """The job with Ctrl-C's default action restored: a suite started in the background (``nohup``, ``&``)
    hands its children SIGINT ignored, and Python then installs no KeyboardInterrupt handler."""
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


@pytest.mark.timeout(300)
def test_ctrl_c_during_generate_says_what_was_kept(tmp_path):
    out = tmp_path / "data"
    cmd = [
        sys.executable,
        "-m",
        "cssdf.cli",
        "generate",
        "--robot",
        "planar2",
        "--samples",
        "40000",
        "--shard-size",
        "500",
        "--out",
        str(out),
    ]
    proc = _start(cmd)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        try:
            if json.loads((out / "manifest.json").read_text())["shards"]:
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    last = [line for line in err.replace("\r", "\n").splitlines() if line.strip()][-1]
    assert last.startswith("cssdf generate: interrupted; ") and "rerun the same command to resume" in last, last
    kept = json.loads((out / "manifest.json").read_text())["shards"]
    assert f"{len(kept)} finished shards" in last


@pytest.mark.timeout(400)
def test_ctrl_c_during_build_then_the_same_command_finishes(tmp_path):
    from pathlib import Path

    urdf = Path(__file__).parents[1] / "build" / "two_link.urdf"
    out = tmp_path / "two_link"
    cmd = [
        sys.executable,
        "-m",
        "cssdf.cli",
        "build",
        str(urdf),
        "--out",
        str(out),
        "--spheres",  # the fit is tests/build's; here the stages after it are interrupted
        str(urdf.with_name("two_link.spheres.yaml")),
        "--budget-hours",
        "0.002",
        "--width",
        "16",
        "--depth",
        "1",
        "--workers",
        "2",
    ]
    proc = _start(cmd)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not list(out.glob("data/val/shard_*.npz")):
        time.sleep(0.2)
    assert proc.poll() is None, "the build ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err[-2000:]
    last = [line for line in err.replace("\r", "\n").splitlines() if line.strip()][-1]
    assert (
        last.startswith("cssdf build: interrupted; stages done (spheres)")
        and "rerun the same command to resume" in last
    ), last
    record = json.loads((out / "build.json").read_text())
    assert record["stages"]["data"]["status"] == "partial" and record["stages"]["data"]["seconds"] > 0
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    record = json.loads((out / "build.json").read_text())
    assert all(v["status"] == "done" for v in record["stages"].values()) and (out / "model.json").exists()
