"""The `ros2` stand-in: ros2run semantics on a fake ament prefix, and the plain refusal of other verbs."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

STANDIN = Path(__file__).resolve().parents[2] / "tools" / "ros2_standin.py"
spec = importlib.util.spec_from_file_location("ros2_standin", STANDIN)
standin = importlib.util.module_from_spec(spec)
spec.loader.exec_module(standin)


def make_prefix(root: Path, package: str, executables: dict[str, str]) -> Path:
    (root / "share/ament_index/resource_index/packages").mkdir(parents=True, exist_ok=True)
    (root / "share/ament_index/resource_index/packages" / package).write_text("")
    for relative, body in executables.items():
        path = root / "lib" / package / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"#!{sys.executable}\n{body}\n")
        path.chmod(0o755)
    return root


def run_standin(args, prefixes, **kwargs):
    env = dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(str(p) for p in prefixes))
    return subprocess.run([sys.executable, str(STANDIN), *args], env=env, capture_output=True, text=True,
                          timeout=30, **kwargs)


def test_first_prefix_holding_the_package_wins(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    first = make_prefix(tmp_path / "a", "pkg", {})
    make_prefix(tmp_path / "b", "pkg", {})
    os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(map(str, (empty, first, tmp_path / "b")))
    assert standin.find_package_prefix("pkg") == first
    assert standin.find_package_prefix("other") is None


def test_executables_are_found_recursively_skipping_hidden_folders(tmp_path):
    prefix = make_prefix(tmp_path, "pkg", {"tool": "", "sub/tool": "", ".hidden/tool": "", "other": ""})
    (prefix / "lib/pkg/notexec").write_text("")
    found = standin.find_executables(prefix / "lib/pkg", "tool")
    assert [p.relative_to(prefix / "lib/pkg").as_posix() for p in found] == ["tool", "sub/tool"]


def test_run_passes_arguments_unchanged_and_mirrors_the_exit_code(tmp_path):
    prefix = make_prefix(tmp_path, "pkg", {
        "echo_args": "import sys; print(repr(sys.argv[1:])); sys.exit(3)"})
    result = run_standin(["run", "pkg", "echo_args", "--x", "1", "--ros-args", "-p", "a:=b"], [prefix])
    assert result.returncode == 3
    assert "['--x', '1', '--ros-args', '-p', 'a:=b']" in result.stdout
    assert "[ros2run]: Process exited with failure 3" in result.stderr


def test_run_reports_unknown_package_missing_and_ambiguous_executables(tmp_path):
    prefix = make_prefix(tmp_path, "pkg", {"dup": "", "sub/dup": ""})
    unknown = run_standin(["run", "nopkg", "x"], [prefix])
    assert unknown.returncode == 1 and "Package 'nopkg' not found" in unknown.stderr
    missing = run_standin(["run", "pkg", "nothing"], [prefix])
    assert missing.returncode == 1 and "No executable found" in missing.stderr
    ambiguous = run_standin(["run", "pkg", "dup"], [prefix])
    assert ambiguous.returncode == 1 and "Multiple executables found:" in ambiguous.stderr


def test_run_with_prefix_wraps_the_command(tmp_path):
    prefix = make_prefix(tmp_path, "pkg", {"hello": "print('hello from child')"})
    result = run_standin(["run", "--prefix", f"{sys.executable} -u", "pkg", "hello"], [prefix])
    assert result.returncode == 0 and "hello from child" in result.stdout


@pytest.mark.parametrize("verb", ["topic", "node", "launch"])
def test_other_verbs_say_they_are_not_available(verb, tmp_path):
    result = run_standin([verb, "list"], [tmp_path])
    assert result.returncode == 2
    assert f"ros2 {verb}: not available here" in result.stderr and "ros2cli" in result.stderr


def test_bag_files_follow_the_metadata(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.mcap").write_bytes(b"\x89MCAP0\r\n")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: mcap\n"
                                       "  relative_file_paths: [bag.mcap]\n")
    files, storage = standin.bag_files(bag)
    assert files == [bag / "bag.mcap"] and storage == "mcap"
    (bag / "metadata.yaml").unlink()
    assert standin.bag_files(bag) == ([bag / "bag.mcap"], "mcap")
