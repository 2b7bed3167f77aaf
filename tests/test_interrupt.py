"""Long calls and process boundaries: a simulation that fails or is interrupted keeps the loop it
has done (``closed_loop`` and ``step`` on the exception), Ctrl-C stops a long simulation
promptly, and a ``fork()`` while another thread is inside the controller gives the child a clear
error instead of a deadlock.

The signal and fork cases run in a subprocess (a hung child is killed by a timeout, and the forked
grandchild by ``SIGALRM``), so a regression fails the test instead of hanging the test run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import tmpc

SETUP = """
import numpy as np, tmpc
robot = tmpc.Robot(wheel_diameter=0.1, track_width=0.1, omega_max=5.0)
ws = tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)


def mk(horizon=1):
    return tmpc.Controller(robot, ws, target=(1.5, 1.5, 0.0), dt=0.5, horizon=horizon,
                           eta=0.75, Q=np.diag([1.0, 1.0, 0.2]), R=np.diag([1.5, 0.5]),
                           beta=10.0)
"""


def mk(horizon: int = 1) -> tmpc.Controller:
    """The controller of ``SETUP`` (Section VI, N = 1)."""
    robot = tmpc.Robot(wheel_diameter=0.1, track_width=0.1, omega_max=5.0)
    ws = tmpc.Workspace.box(xmin=-2.0, xmax=2.0, ymin=-2.0, ymax=2.0)
    return tmpc.Controller(robot, ws, target=(1.5, 1.5, 0.0), dt=0.5, horizon=horizon,
                           eta=0.75, Q=np.diag([1.0, 1.0, 0.2]), R=np.diag([1.5, 0.5]),
                           beta=10.0)  # fmt: skip


X0 = [1.5, -1.5, 0.0]


def run_script(body: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    code = SETUP + textwrap.dedent(body)
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


# --- the loop survives a failed step -----------------------------------------------------------


def test_a_rejected_start_carries_the_empty_loop() -> None:
    c = mk()
    with pytest.raises(tmpc.TmpcError, match="`x0`") as info:
        tmpc.simulate(c, [3.0, 0.0, 0.0], steps=5)
    e = info.value
    assert e.step == 0  # type: ignore[attr-defined]
    cl = e.closed_loop  # type: ignore[attr-defined]
    assert isinstance(cl, tmpc.ClosedLoop)
    np.testing.assert_array_equal(cl.x, [[3.0, 0.0, 0.0]])
    assert cl.u.shape == (0, 2) and cl.value.shape == (0,) and cl.paths == []
    assert cl.decrease_margin.shape == (0,) and cl.predicted_x.shape == (0, 3)


def test_an_error_without_a_loop_has_no_loop_attributes() -> None:
    # bad arguments rejected before the loop starts are plain TmpcErrors
    c = mk()
    with pytest.raises(tmpc.TmpcError, match="`steps`") as info:
        tmpc.simulate(c, X0, steps=-1)
    assert not hasattr(info.value, "closed_loop")


# --- Ctrl-C -------------------------------------------------------------------------------------

INTERRUPTED = """
import signal, sys, time
# Python installs its KeyboardInterrupt handler only if SIGINT is not ignored at startup; a
# child of a background job inherits an ignored SIGINT (POSIX shells), so install it here
signal.signal(signal.SIGINT, signal.default_int_handler)
ctrl = mk()
ctrl.step([0.0, 0.0, 0.0])  # warm caches before the timed part
print("ready", flush=True)
try:
    # long enough to outlast the 1 s wait (about 16 us per step parked at x*: about 30 s;
    # 100_000 steps took 1.6 s and could finish before the signal)
    tmpc.simulate(ctrl, [1.5, -1.5, 0.0], steps=2_000_000)
except KeyboardInterrupt as e:
    cl, k = e.closed_loop, e.step
    ok = (k > 0 and cl.x.shape == (k + 1, 3) and cl.u.shape == (k, 2)
          and cl.value.shape == (k,) and len(cl.paths) == k
          and cl.decrease_margin.shape == (k - 1,)
          and list(cl.x[0]) == [1.5, -1.5, 0.0] and cl.paths[0] == "cold")
    print("interrupted", k, ok, flush=True)
    sys.exit(0 if ok else 3)
print("finished", flush=True)
sys.exit(2)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_interrupts_a_long_simulation_promptly() -> None:
    p = subprocess.Popen(
        [sys.executable, "-c", SETUP + INTERRUPTED],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout is not None
        assert p.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        sent = time.monotonic()
        p.send_signal(signal.SIGINT)
        line = p.stdout.readline()  # blocks until the child reacts
        latency = time.monotonic() - sent
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert line.startswith("interrupted"), (line, out, err)
    assert line.split()[2] == "True", line
    assert p.returncode == 0, err
    # checked every ~20 ms; a warm step takes under a millisecond (generous bound)
    assert latency < 1.5, latency


# --- fork() -------------------------------------------------------------------------------------

FORKED = """
import os, signal, sys, threading, time
busy, idle = mk(), mk()
started = threading.Event()


def work():
    started.set()
    tmpc.simulate(busy, [1.5, -1.5, 0.0], steps=2_000_000)  # holds busy's lock for long


threading.Thread(target=work, daemon=True).start()
started.wait()
time.sleep(0.5)
pid = os.fork()
if pid == 0:
    signal.alarm(30)  # a deadlocked child is killed by SIGALRM
    code = 0
    try:
        busy.step([0.0, 0.0, 0.0])
        code = 10
    except tmpc.SolverError as e:
        if "fork" not in str(e) or "new controller" not in str(e):
            code = 11
        print("child:", e, flush=True)
    try:
        busy.reset()
        code = 12
    except tmpc.SolverError:
        pass
    # a controller that no thread used at the fork, and a new one, work in the child
    if idle.step([0.0, 0.0, 0.0]).shape != (2,):
        code = 13
    if mk().step([0.0, 0.0, 0.0]).shape != (2,):
        code = 14
    os._exit(code)
_, status = os.waitpid(pid, 0)
print("child status", status, flush=True)
os._exit(os.waitstatus_to_exitcode(status) if status else 0)
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork()")
def test_fork_during_a_solve_gives_the_child_an_error_not_a_deadlock() -> None:
    r = run_script(FORKED, timeout=120)
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
    assert "in use" in r.stdout, r.stdout


REENTRANT = """
import signal, sys
ctrl = mk()
seen = []


def handler(signum, frame):
    # a handler that uses the controller simulate is running: an error, not a self-deadlock
    try:
        ctrl.reset()
    except tmpc.SolverError as e:
        seen.append(str(e))
        raise


signal.signal(signal.SIGALRM, handler)
signal.setitimer(signal.ITIMER_REAL, 0.5)
try:
    tmpc.simulate(ctrl, [1.5, -1.5, 0.0], steps=2_000_000)
except tmpc.SolverError as e:
    ok = "already in use by this thread" in str(e) and e.step > 0 and bool(seen)
    print("raised", ok, flush=True)
    ctrl.reset()  # usable again afterwards
    sys.exit(0 if ok else 3)
sys.exit(2)
"""


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs setitimer()")
def test_a_signal_handler_calling_the_busy_controller_gets_an_error() -> None:
    r = run_script(REENTRANT, timeout=60)
    assert r.returncode == 0, (r.returncode, r.stdout, r.stderr)
    assert "raised True" in r.stdout
