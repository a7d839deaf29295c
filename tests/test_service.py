"""hexapod run: the onboard service on the real driver stack (board + IMU emulators).

Operator arms over UDP, walks, then SIGINT: the robot sits down and the service
exits cleanly. Runs in real time (~10 s), hence slow.
"""
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from hexapod.tools.command_server import send_command

pytestmark = pytest.mark.slow


def _free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _wait_for(proc, lines, text, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if line:
            lines.append(line.rstrip())
            if text in line:
                return True
        elif proc.poll() is not None:
            return False
    return False


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="the board emulator needs a pty")
def test_service_arms_walks_and_sits_down_on_sigint(tmp_path):
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "hexapod.tools.cli", "run", "--emulator",
         "--listen", "127.0.0.1:%d" % port, "--log-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    lines = []
    try:
        assert _wait_for(proc, lines, "state: disarmed", 20), lines
        # nothing happens until the operator arms it
        time.sleep(0.5)
        assert not any("calibrating" in x for x in lines)
        assert send_command({"mode": "arm"}, "127.0.0.1", port) is None
        assert _wait_for(proc, lines, "state: ready", 20), lines
        bad = send_command({"mode": "dance"}, "127.0.0.1", port, wait_reply=2.0)
        assert bad is not None and "unknown command mode" in bad["error"]
        send_command({"vy": 0.05}, "127.0.0.1", port)
        assert _wait_for(proc, lines, "state: walking", 5), lines
        proc.send_signal(signal.SIGINT)
        assert _wait_for(proc, lines, "state: sitting", 5), lines
        assert _wait_for(proc, lines, "state: disarmed", 20), lines
        assert _wait_for(proc, lines, "hexapod run: stopped in state disarmed", 10), lines
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    logs = list(tmp_path.glob("run-*.jsonl"))
    assert len(logs) == 1
    from hexapod.tools.telemetry import read_log
    header, recs = read_log(str(logs[0]))
    assert header["source"] == "emulator"
    states = [r["state"] for r in recs]
    assert states[0] == "disarmed" and states[-1] == "disarmed" and "walking" in states
