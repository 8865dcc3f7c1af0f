"""Start nodes as child processes, as a ROS 2 launch file does, and always end them.

A :class:`Launch` runs the package's executables — the same ones ``ros2 run auv_planner_ros
EXE`` runs — with ``--ros-args -p name:=value`` overrides, in one ROS domain, each with its
log in a file. Leaving it (normally, on an exception, on Ctrl-C) stops every child still
running: SIGINT first (rclpy shuts down, a recorder finalises its bag), SIGTERM and SIGKILL
after a grace period each, in the reverse order of starting unless told otherwise. Children
run in sessions of their own, so a Ctrl-C in the terminal reaches the parent only and the
parent decides the order; each child also gets SIGTERM from the kernel should the parent
die without cleaning up (``PR_SET_PDEATHSIG``), so none is left behind.

    with Launch(domain_id=5, log_dir=Path('logs')) as launch:
        pub = launch.start('map_publisher', {'terrain': 'seabed'})
        ...
        if launch.exited():          # a child died: say so, stop the rest
            ...
"""
from __future__ import annotations

import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
from typing import Any, Iterable, Mapping

__all__ = ['ChildProcess', 'Launch', 'executable', 'ros_value', 'ros_arguments']

PACKAGE = 'auv_planner_ros'
_PR_SET_PDEATHSIG = 1


def ros_value(v: Any) -> str:
    """A parameter value as ``-p name:=VALUE`` takes it (YAML: lists, lower-case booleans)."""
    if isinstance(v, (list, tuple)):
        return '[' + ','.join(ros_value(x) for x in v) + ']'
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)


def ros_arguments(params: Mapping[str, Any]) -> list[str]:
    """``--ros-args -p k:=v ...`` for ``params``."""
    args = ['--ros-args']
    for k, v in params.items():
        args += ['-p', f'{k}:={ros_value(v)}']
    return args


def executable(name: str) -> list[str]:
    """The command that runs the package executable ``name``: the console script beside this
    interpreter (a venv), else where ``ros2 run`` looks (``<prefix>/lib/auv_planner_ros/`` of
    the package's install space in the ament index), else the module itself."""
    dirs = [Path(sys.executable).parent]
    try:
        from ament_index_python.packages import get_package_prefix, PackageNotFoundError
        try:
            dirs.append(Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE)
        except (PackageNotFoundError, OSError):   # OSError: no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    for d in dirs:
        exe = d / name
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    return [sys.executable, '-m', f'{PACKAGE}.ros.{name}']


try:   # looked up here: the child between fork and exec should only call it
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):   # not Linux
    _prctl = None


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (strictly: when the thread
    that started it ends, so children are started from the main thread)."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class ChildProcess:
    """One executable run with parameter overrides; output to ``log``."""

    def __init__(self, name: str, params: Mapping[str, Any], *, domain_id: int,
                 log: Path, extra_args: Iterable[str] = (), command: Iterable[str] = (),
                 env: Mapping[str, str] | None = None) -> None:
        """``command`` replaces the looked-up executable (e.g. one of an install space);
        ``env`` adds to the environment."""
        self.name = name
        self.log = log
        log.parent.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(domain_id),
                   PYTHONUNBUFFERED='1')
        self._fh = open(log, 'w')
        self.args = (list(command) or executable(name)) + ros_arguments(params) \
            + list(extra_args)
        self.proc = subprocess.Popen(self.args, env=env, stdout=self._fh,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True,
                                     preexec_fn=_die_with_parent if _prctl else None)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def output(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        try:
            return self.log.read_text(errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 15) -> str:
        return '\n'.join(self.output().splitlines()[-lines:])

    def stop(self, *, grace: float = 15.0) -> int:
        """SIGINT, then SIGTERM and SIGKILL after ``grace`` seconds each; the exit status."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                continue
        code = self.proc.wait()
        self._fh.close()
        return code


class Launch:
    """Children started in one ROS domain, all stopped on leaving (module doc)."""

    def __init__(self, *, domain_id: int, log_dir: Path, grace: float = 15.0) -> None:
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.grace = grace
        self.children: list[ChildProcess] = []

    def start(self, name: str, params: Mapping[str, Any], *,
              extra_args: Iterable[str] = ()) -> ChildProcess:
        child = ChildProcess(name, params, domain_id=self.domain_id,
                             log=self.log_dir / f'{name}.log', extra_args=extra_args)
        self.children.append(child)
        return child

    def exited(self) -> ChildProcess | None:
        """The first child that is no longer running, if any."""
        return next((c for c in self.children if not c.alive()), None)

    def stop(self, first: Iterable[ChildProcess] = ()) -> dict[str, int]:
        """Stop ``first`` in that order, then the rest newest first; exit status by name."""
        order = list(first) + [c for c in reversed(self.children) if c not in first]
        codes: dict[str, int] = {}
        for c in order:
            try:
                codes[c.name] = c.stop(grace=self.grace)
            except KeyboardInterrupt:   # a second Ctrl-C: no more grace for anyone
                for rest in order:
                    if rest.alive():
                        rest.proc.kill()
                        rest.proc.wait()
                raise
        return codes

    def __enter__(self) -> 'Launch':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
