"""A small stand-in for the `ros2` command where ros2cli is not installed (ROS 2 from PyPI wheels).

Implements `ros2 run` with the semantics of ros2run (Jazzy) and `ros2 bag info` through rosbags; any other
verb says plainly that it is not available and how to get the full CLI.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

FULL_CLI_HINT = (
    "the full ros2 command line (ros2cli) is not on PyPI; install ROS 2 Jazzy from its Debian/Ubuntu "
    "packages (https://docs.ros.org/en/jazzy/Installation.html) to get it. "
    "This stand-in supports: ros2 run, ros2 bag info."
)

USAGE = "usage: ros2 <verb> ...\n  run [--prefix PREFIX] package_name executable_name [argv ...]\n  bag info <bag>"


def find_package_prefix(package: str) -> Path | None:
    """First AMENT_PREFIX_PATH entry that registers `package` in its ament index."""
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and (Path(entry) / "share/ament_index/resource_index/packages" / package).is_file():
            return Path(entry)
    return None


def find_executables(lib_dir: Path, name: str) -> list[Path]:
    """Executable files named `name` under lib_dir, recursively, hidden folders skipped, sorted."""
    found = []
    for dirpath, dirnames, filenames in os.walk(lib_dir):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            path = Path(dirpath) / filename
            if filename == name and os.access(path, os.X_OK) and path.is_file():
                found.append(path)
    return found


def run_verb(argv: list[str]) -> int:
    prefix_cmd: list[str] = []
    while argv and argv[0].startswith("--prefix"):
        if argv[0] == "--prefix":
            if len(argv) < 2:
                print("ros2 run: error: argument --prefix: expected one argument", file=sys.stderr)
                return 2
            prefix_cmd, argv = shlex.split(argv[1]), argv[2:]
        else:
            prefix_cmd, argv = shlex.split(argv[0].split("=", 1)[1]), argv[1:]
    if len(argv) < 2:
        print("usage: ros2 run [--prefix PREFIX] package_name executable_name [argv ...]", file=sys.stderr)
        return 2
    package, executable, rest = argv[0], argv[1], argv[2:]
    prefix = find_package_prefix(package)
    if prefix is None:
        print(f"Package '{package}' not found", file=sys.stderr)
        return 1
    matches = find_executables(prefix / "lib" / package, executable)
    if not matches:
        print("No executable found", file=sys.stderr)
        return 1
    if len(matches) > 1:
        print("Multiple executables found:", file=sys.stderr)
        for match in matches:
            print(f"- {match}", file=sys.stderr)
        return 1
    return run_child(prefix_cmd + [str(matches[0])] + rest)


def run_child(cmd: list[str]) -> int:
    """Run without a shell in our process group and mirror the child's exit status.

    As in ros2run, a Ctrl-C (SIGINT to the foreground process group) reaches the child directly and the
    stand-in keeps waiting for it to shut down; SIGTERM sent to the stand-in alone is forwarded.
    """
    child = subprocess.Popen(cmd)
    signal.signal(signal.SIGINT, lambda _signum, _frame: None)
    signal.signal(signal.SIGTERM, lambda signum, _frame: child.send_signal(signum))
    returncode = child.wait()
    if returncode != 0:
        if returncode < 0:
            try:
                reason = signal.Signals(-returncode).name
            except ValueError:
                reason = str(-returncode)
            print(f"[ros2run]: {reason}", file=sys.stderr)
        else:
            print(f"[ros2run]: Process exited with failure {returncode}", file=sys.stderr)
    return returncode


def bag_verb(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] != "info":
        print(f"ros2 bag {' '.join(argv[:1])}: not available here; only 'ros2 bag info <bag>' is. "
              + FULL_CLI_HINT, file=sys.stderr)
        return 2
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        print("ros2 bag info needs the rosbags package (pip install rosbags)", file=sys.stderr)
        return 1
    path = Path(argv[1])
    if not path.exists():
        print(f"[ERROR] [ros2bag]: bag path does not exist: {path}", file=sys.stderr)
        return 1
    try:
        with AnyReader([path]) as reader:
            print_bag_info(path, reader)
    except Exception as error:  # rosbags raises several unrelated types for broken bags
        print(f"[ERROR] [ros2bag]: cannot read bag {path}: {error}", file=sys.stderr)
        print("If its recorder was killed, repair it with: python -m interscene_core.bagio reindex "
              f"{path}", file=sys.stderr)
        return 1
    return 0


def bag_files(path: Path) -> tuple[list[Path], str]:
    """The storage files of a bag (a rosbag2 directory with metadata.yaml, or one file) and its
    storage id, as metadata.yaml states them (else from the file suffixes)."""
    import yaml

    if path.is_dir() and (path / "metadata.yaml").is_file():
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return [path / name for name in info["relative_file_paths"]], info["storage_identifier"]
    files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3")) if path.is_dir() else [path]
    return files, "mcap" if any(p.suffix == ".mcap" for p in files) else "sqlite3"


def print_bag_info(path: Path, reader) -> None:
    duration_s = (reader.end_time - reader.start_time) / 1e9 if reader.message_count else 0.0
    files, storage = bag_files(path)
    size = sum(p.stat().st_size for p in files)
    print(f"Files:             {', '.join(p.name for p in files)}")
    print(f"Bag size:          {size / 1e6:.1f} MB")
    print(f"Storage id:        {storage}")
    print(f"Duration:          {duration_s:.3f}s")
    print(f"Start:             {reader.start_time / 1e9:.3f}")
    print(f"End:               {reader.end_time / 1e9:.3f}")
    print(f"Messages:          {reader.message_count}")
    print("Topic information:")
    for connection in sorted(reader.connections, key=lambda c: c.topic):
        print(f"    Topic: {connection.topic} | Type: {connection.msgtype} | "
              f"Count: {connection.msgcount} | Serialization Format: cdr")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        print(FULL_CLI_HINT)
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb == "run":
        return run_verb(rest)
    if verb == "bag":
        return bag_verb(rest)
    print(f"ros2 {verb}: not available here. " + FULL_CLI_HINT, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
