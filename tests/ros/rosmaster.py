"""A real ROS 1 master (``roscore``) on loopback for tests, and process clean-up helpers.

Every wait has a timeout; :meth:`RosCore.stop` leaves no process behind (roscore starts
rosmaster and rosout in their own sessions, so they are tracked by pid, not by group).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
import xmlrpc.client
from pathlib import Path


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def children_of(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may contain spaces, so split after the last ')'
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def stop_process(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> int:
    """SIGINT (what rospy and roslaunch shut down on), then SIGKILL of its group after ``timeout``."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)
    return int(proc.returncode)


class RosCore:
    """``roscore -p PORT`` with its own ROS_HOME / log folder under ``root``."""

    def __init__(self, root: Path) -> None:
        if shutil.which("roscore") is None:
            raise RuntimeError(
                "roscore not found: the ROS tests need Debian's ROS 1 (run scripts/setup.sh as root, "
                "or set MONOHAZARD_SKIP_ROS_TESTS=1 to skip them explicitly)"
            )
        self.root = root
        self.port = free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.env = {k: v for k, v in os.environ.items() if k not in ("ROS_HOSTNAME", "ROS_NAMESPACE")}
        self.env.update(
            ROS_MASTER_URI=self.uri,
            ROS_IP="127.0.0.1",
            ROS_HOME=str(root / "ros_home"),
            ROS_LOG_DIR=str(root / "ros_log"),
            PYTHONUNBUFFERED="1",
        )
        self.log = root / "roscore.log"
        self.proc: subprocess.Popen[bytes] | None = None
        self.children: list[int] = []

    def start(self, timeout: float = 30.0) -> None:
        with self.log.open("wb") as fh:
            self.proc = subprocess.Popen(
                ["roscore", "-p", str(self.port)],
                env=self.env,
                stdout=fh,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        master = xmlrpc.client.ServerProxy(self.uri)
        deadline = time.monotonic() + timeout
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"roscore exited with {self.proc.returncode}: {self.log.read_text()[-2000:]}")
            try:
                code, _msg, _state = master.getSystemState("/monohazard_test")
                # rosout registers shortly after the master answers
                if code == 1 and any("/rosout" in nodes for _t, nodes in _state[1]):
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"roscore did not come up within {timeout} s: {self.log.read_text()[-2000:]}")
            time.sleep(0.1)
        self.children = children_of(self.proc.pid)

    def stop(self) -> list[int]:
        """Stop roscore and its children; returns the pids still alive afterwards (should be none)."""
        if self.proc is not None:
            self.children = sorted(set(self.children) | set(children_of(self.proc.pid)))
            stop_process(self.proc, 15.0)
        deadline = time.monotonic() + 10.0
        while any(alive(p) for p in self.children) and time.monotonic() < deadline:
            time.sleep(0.1)
        for p in self.children:
            if alive(p):
                os.kill(p, signal.SIGKILL)
        time.sleep(0.2)
        return [p for p in self.children if alive(p)]
