"""Ctrl-C in a long job: one line saying what was kept and how to resume, no traceback."""

import json
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.timeout(300)
def test_ctrl_c_during_generate_says_what_was_kept(tmp_path):
    out = tmp_path / "data"
    cmd = [sys.executable, "-m", "cssdf.cli", "generate", "--robot", "planar2", "--samples", "40000",
           "--shard-size", "500", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
