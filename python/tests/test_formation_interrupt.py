"""Ctrl-C during `formation.run` stops the run cleanly: KeyboardInterrupt in Python, the log
readable up to where it stopped, no plant or agent process and no shared memory left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import formation

CHILD = textwrap.dedent("""
    import os, signal, sys, formation
    # Python's own Ctrl-C handler, as in a terminal or a notebook (a child of a background job
    # starts with SIGINT ignored, and Python then installs none).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    kw = {"iox_prefix": sys.argv[2]} if MULTI else {}
    try:
        formation.run("chain-10", out=sys.argv[1], multi_process=MULTI, duration=600,
                      realtime=1, plots=False, **kw)
        print("finished")
    except KeyboardInterrupt:
        mine = [p for p in os.listdir("/proc") if p.isdigit()
                and open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1] == str(os.getpid())]
        print("interrupted", len(mine))
""")


def iox_files(prefix: str) -> list[Path]:
    """Every iceoryx2 file whose name holds `prefix` under /dev/shm and /tmp/iceoryx2."""
    found = []
    for root in (Path("/dev/shm"), Path("/tmp/iceoryx2")):
        if root.exists():
            found += [p for p in root.rglob("*") if prefix in p.name]
    return found


def interrupt_a_run(tmp_path: Path, multi: bool) -> str:
    """Starts a paced run in a Python child, sends it SIGINT once the run has started, and
    returns what the child printed."""
    out, prefix = tmp_path / "run", f"pyint{uuid.uuid4().hex[:10]}"
    code = CHILD.replace("MULTI", str(multi))
    child = subprocess.Popen([sys.executable, "-c", code, str(out), prefix],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "log.bin").exists() or (out / "log.bin").stat().st_size < 4096:
            assert time.monotonic() < deadline, "the run did not start"
            assert child.poll() is None, child.communicate()
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(child.pid, signal.SIGINT)
        stdout, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert stdout.strip() == "interrupted 0", (stdout, stderr)
    assert iox_files(prefix) == []
    log = formation.log.open_log(out)
    assert len(log.records) > 0 and log.records["step"][-1] > 0
    return stderr


def test_ctrl_c_stops_a_multi_process_run_and_leaves_nothing(tmp_path: Path):
    interrupt_a_run(tmp_path, multi=True)


def test_ctrl_c_stops_an_in_process_run(tmp_path: Path):
    interrupt_a_run(tmp_path, multi=False)
