"""House rules that keep the packages honest: ROS-free cores, package boundaries, metadata."""
import ast
import configparser
import importlib.metadata
import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ["seal_msgs_py", "seal_sim", "seal_observer", "seal_controller", "seal_planner"]
ROS_MODULES = {"rclpy", "rcl_interfaces", "rosidl_runtime_py", "rosidl_parser", "builtin_interfaces", "rosgraph_msgs", "ament_index_python"}
FLIGHT_STACK = {"seal_observer", "seal_controller", "seal_planner"}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods.add(node.module)
    return mods


def is_ros(mod: str) -> bool:
    top = mod.split(".")[0]
    return top in ROS_MODULES or top.endswith("_msgs") or top.endswith("_srvs")


def py_files(folder: Path):
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def test_cores_never_import_ros():
    offenders = []
    cores = [ROOT / p / p / "core" for p in PACKAGES if (ROOT / p / p / "core").is_dir()]
    assert len(cores) >= 4
    for core in cores:
        for f in py_files(core):
            bad = sorted(m for m in imported_modules(f) if is_ros(m))
            if bad:
                offenders.append(f"{f.relative_to(ROOT)}: {bad}")
    assert not offenders, "core modules import ROS:\n" + "\n".join(offenders)


ROS_ADAPTERS = ("convert.py", "node_runner.py", "ros_params.py", "seal_node.py", "managed.py")  # ROS-facing: messages, main(), parameters, node base


def test_seal_msgs_py_is_ros_free_except_its_ros_adapters():
    for f in py_files(ROOT / "seal_msgs_py" / "seal_msgs_py"):
        if f.name in ROS_ADAPTERS:
            continue
        bad = sorted(m for m in imported_modules(f) if is_ros(m) and not m.startswith("ament_index_python"))
        assert not bad, f"{f.name} imports {bad}"


def test_the_scan_catches_an_offender(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("import numpy\nfrom nav_msgs.msg import Odometry\nimport rclpy.node\n")
    assert sorted(m for m in imported_modules(f) if is_ros(m)) == ["nav_msgs.msg", "rclpy.node"]


def test_package_boundaries():
    """The simulator imports nothing of the flight stack; packages use each other only via seal_msgs_py."""
    for pkg in PACKAGES:
        for f in py_files(ROOT / pkg / pkg):
            others = {m.split(".")[0] for m in imported_modules(f)} & (set(PACKAGES) - {pkg, "seal_msgs_py"})
            assert not others, f"{f.relative_to(ROOT)} imports {sorted(others)}"
        if pkg == "seal_sim":
            for f in py_files(ROOT / pkg):
                assert not ({m.split(".")[0] for m in imported_modules(f)} & FLIGHT_STACK), f


def test_top_level_layout():
    for name in ("setup.py", "setup.cfg", "pyproject.toml"):
        assert not (ROOT / name).exists(), f"a root {name} stops colcon from finding the packages"
    dirs = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")}
    dirs -= {"build", "install", "log", "runs"}  # colcon / run outputs, git-ignored
    assert dirs == set(PACKAGES) | {"scripts", "tests"}


def setup_console_scripts(pkg: str) -> list[str]:
    tree = ast.parse((ROOT / pkg / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    return [ast.literal_eval(e).split("=")[0].strip() for e in v.elts]
    return []


@pytest.mark.parametrize("pkg", PACKAGES)
def test_ament_python_metadata(pkg):
    d = ROOT / pkg
    root = ET.parse(d / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.find("export/build_type").text == "ament_python"
    assert root.findtext("buildtool_depend") == "ament_python"
    deps = {e.text for e in root.iter() if e.tag.endswith("depend")}
    if pkg != "seal_msgs_py":
        assert "seal_msgs_py" in deps and "rclpy" in deps
    assert (d / "resource" / pkg).is_file()
    cfg = configparser.ConfigParser()
    cfg.read(d / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"
    assert "[build-system]" in (d / "pyproject.toml").read_text()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_console_scripts_installed_on_path(pkg):
    declared = setup_console_scripts(pkg)
    installed = {ep.name for ep in importlib.metadata.distribution(pkg).entry_points if ep.group == "console_scripts"}
    assert set(declared) == installed, f"{pkg}: setup.py declares {declared}, the venv has {sorted(installed)}: run make setup"
    bindir = str(Path(sys.executable).parent)
    for exe in declared:
        assert shutil.which(exe, path=bindir), f"{exe} is not on PATH ({bindir})"
