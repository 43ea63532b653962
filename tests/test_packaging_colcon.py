"""colcon build of the five packages into a temporary workspace, then every executable starts
from ``install/<pkg>/lib/<pkg>/<exe>`` (the path ``ros2 run <pkg> <exe>`` executes) after
``source install/setup.bash``."""
import ast
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ["seal_msgs_py", "seal_sim", "seal_observer", "seal_controller", "seal_planner"]
COLCON = Path(sys.executable).parent / "colcon"
#: executables that are one-shot tools run to completion by their own test, not started with the nodes
TOOLS = {"seal_warmup"}


def declared_scripts(pkg):
    tree = ast.parse((ROOT / pkg / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    return [ast.literal_eval(e).split("=")[0].strip() for e in v.elts]
    return []


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws")
    # build from a copy so the build leaves nothing in the source tree
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, ws / "src" / pkg, ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    r = subprocess.run([str(COLCON), "build", "--base-paths", "src", "--event-handlers", "console_direct-"],
                       cwd=ws, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return ws


def _warm(workspace, env, *args):
    exe = workspace / "install" / "seal_msgs_py" / "lib" / "seal_msgs_py" / "seal_warmup"
    assert exe.is_file(), f"{exe} missing"
    return subprocess.run(["bash", "-c", f"source install/setup.bash && exec {exe} {' '.join(args)}"], cwd=workspace,
                          env=env, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def warmed(workspace):
    """The documented step after ``colcon build``: ``ros2 run seal_msgs_py seal_warmup`` (one
    process compiles every kernel into the install's empty cache)."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    return _warm(workspace, env)


@pytest.mark.slow
@pytest.mark.ros
def test_colcon_install_warms_up_every_kernel_in_one_process(workspace, warmed, ros_env):
    """``seal_warmup`` on the fresh install compiles every package's kernels (found through the
    ``seal_py.warmup`` entry points of the installed packages) and leaves the stamp that
    ``--if-cold`` (the launcher's check) recognises."""
    r = warmed
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "every compiled kernel ready" in r.stdout
    for pkg in PACKAGES:
        assert f"{pkg} " in r.stdout, f"{pkg} was not warmed up: {r.stdout}"
    r = _warm(workspace, ros_env, "--if-cold")
    assert r.returncode == 0 and "cache is warm" in r.stdout, r.stdout + r.stderr


@pytest.mark.slow
@pytest.mark.ros
def test_colcon_build_and_every_executable_starts(workspace, warmed, ros_env):
    """Every executable of the warmed-up install starts at once and stops cleanly on SIGINT
    (nodes starting together on an *empty* cache: tests/test_warmup.py)."""
    procs = {}
    for pkg in PACKAGES:
        assert (workspace / "install" / pkg / "share" / pkg / "package.xml").is_file()
        assert (workspace / "install" / "share" / "ament_index").exists() or \
            (workspace / "install" / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        for exe in declared_scripts(pkg):
            if exe in TOOLS:
                continue
            path = workspace / "install" / pkg / "lib" / pkg / exe
            assert path.is_file(), f"{path} missing: ros2 run {pkg} {exe} would fail"
            cmd = f"source install/setup.bash && exec {path}"
            procs[f"{pkg}/{exe}"] = subprocess.Popen(["bash", "-c", cmd], cwd=workspace, env=ros_env,
                                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert procs, "no executables declared"
    try:
        deadline = time.time() + 25.0  # imports alone take seconds on a loaded 2-core machine
        while time.time() < deadline and any(p.poll() is None for p in procs.values()):
            time.sleep(0.2)
        for p in procs.values():
            if p.poll() is None:  # a node: still running after start-up -> stop it like Ctrl-C
                p.send_signal(signal.SIGINT)
        for name, p in procs.items():
            try:
                out, _ = p.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
                pytest.fail(f"{name} did not stop on SIGINT:\n{out[-2000:]}")
            assert p.returncode == 0, f"{name} exited {p.returncode}:\n{out[-2000:]}"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()

