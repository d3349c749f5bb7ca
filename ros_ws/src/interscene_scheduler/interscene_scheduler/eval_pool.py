"""The scene evaluation's worker processes: domain ids, start, dispatch of trials, loss handling.

Each worker (eval_worker) is a process in its own session with its own ROS_DOMAIN_ID, reserved
through domain_coordinator (the port-based reservation the tests use) starting above the
caller's own domain id, so workers never see each other's graphs or the caller's. A worker that
dies or does not answer within eval_trials.wall_budget is stopped (its graph's process groups
too), its trial is recorded as failed with the reason and a log tail, and it is restarted in a
fresh domain (at most MAX_RESTARTS times per slot). A worker whose graph does not come up aborts the evaluation.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from interscene_core.scheduling import codes, error_name

from .eval_trials import TrialSpec, next_trial, wall_budget

MAX_RESTARTS = 2
MAX_DOMAIN_ID = 100  # domain_coordinator's range


class DomainIds:
    """Distinct domain ids in 1..100 other than ``parent``: the next free ones above it (wrapping
    around), each held until ``stack`` closes (without domain_coordinator: just the next ones)."""

    def __init__(self, stack: contextlib.ExitStack, parent: int):
        self.stack = stack
        self.candidates = iter([(parent + k - 1) % MAX_DOMAIN_ID + 1 for k in range(1, MAX_DOMAIN_ID + 1)
                                if (parent + k - 1) % MAX_DOMAIN_ID + 1 != parent])
        try:
            from domain_coordinator import domain_id
        except ImportError:
            domain_id = None
        self.domain_id = domain_id

    def reserve(self) -> int:
        if self.domain_id is None:
            return next(self.candidates)
        return self.stack.enter_context(self.domain_id(lambda: next(self.candidates)))


def _is_graph_process(pid: int) -> bool:
    """Whether ``pid`` still runs one of the graph's ``ros2 run interscene_...`` commands (not a
    process that got the id of an exited one)."""
    try:
        return b"interscene_" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


@dataclass
class Slot:
    index: int
    domain: int
    log: Path
    proc: subprocess.Popen | None = None
    scene: str | None = None
    trial: TrialSpec | None = None
    sent_at: float = 0.0
    restarts: int = 0
    pgids: list[int] = field(default_factory=list)
    graphs: list[dict] = field(default_factory=list)


class WorkerPool:
    def __init__(self, count: int, out: Path, worker_args: list[str], trial_timeout_s: float, parent_domain: int,
                 stack: contextlib.ExitStack):
        self.out, self.worker_args, self.trial_timeout_s = out, worker_args, trial_timeout_s
        self.events: queue.Queue = queue.Queue()
        self.domains = DomainIds(stack, parent_domain)
        self.slots = [Slot(i, self.domains.reserve(), out / "logs" / f"worker{i}.log") for i in range(count)]
        self.trials: list[dict] = []
        self.abort: dict | None = None

    # --- processes ------------------------------------------------------------------------------
    def spawn(self, slot: Slot) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(slot.domain), PYTHONUNBUFFERED="1")
        slot.log.parent.mkdir(parents=True, exist_ok=True)
        with open(slot.log, "ab") as log:
            slot.proc = subprocess.Popen(
                [sys.executable, "-m", "interscene_scheduler.eval_worker", "--worker-id", str(slot.index),
                 "--out", str(self.out), *self.worker_args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=log, env=env, text=True, bufsize=1, start_new_session=True)
        slot.scene, slot.pgids = None, []
        proc = slot.proc
        threading.Thread(target=self._read, args=(slot.index, proc), daemon=True).start()

    def _read(self, index: int, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            try:
                self.events.put((index, proc, json.loads(line)))
            except json.JSONDecodeError:
                continue
        self.events.put((index, proc, None))

    def stop(self, slot: Slot, grace_s: float = 20.0) -> None:
        """Ask the worker to quit, then SIGTERM / SIGKILL it; then kill what is left of its graph."""
        proc = slot.proc
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(BrokenPipeError, OSError, ValueError):
                proc.stdin.write('{"cmd": "quit"}\n')
                proc.stdin.flush()
            for sig, wait_s in ((None, grace_s), (signal.SIGTERM, 15.0), (signal.SIGKILL, 5.0)):
                if sig is not None:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, sig)
                try:
                    proc.wait(timeout=wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if proc is not None and proc.returncode != 0:
            for pgid in slot.pgids:  # a graph left behind by a worker that did not stop it itself
                if _is_graph_process(pgid):
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.killpg(pgid, signal.SIGKILL)
        slot.proc, slot.pgids = None, []

    def log_tail(self, slot: Slot, lines: int = 25) -> str:
        try:
            return "\n".join(slot.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    # --- dispatch -------------------------------------------------------------------------------
    def assign(self, slot: Slot, pending: list[TrialSpec]) -> None:
        busy = [s.scene for s in self.slots if s is not slot and s.trial is not None]
        trial = next_trial(pending, slot.scene, busy)
        slot.trial = trial
        if trial is None:
            self.stop(slot)
            return
        slot.scene, slot.sent_at = trial.scene, time.monotonic()
        try:
            slot.proc.stdin.write(json.dumps(trial.to_command(self.trial_timeout_s)) + "\n")
            slot.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass  # its end of output comes as an event and is handled there

    def lose(self, slot: Slot, why: str, pending: list[TrialSpec]) -> None:
        """The worker died or hangs: record its trial as failed, stop it, restart it if allowed."""
        trial, waited = slot.trial, time.monotonic() - slot.sent_at
        tail = self.log_tail(slot)
        self.stop(slot, grace_s=2.0)
        if trial is not None:
            self.trials.append({
                "scene": trial.scene, "plan": trial.plan, "trial_index": trial.trial_index,
                "trial_seed": trial.seed, "worker": slot.index, "success": False, "timed_out": False,
                "error_code": codes.UNKNOWN, "error_name": error_name(codes.UNKNOWN),
                "error_msg": f"evaluation: worker {slot.index} {why}", "steps": [], "wall_s": round(waited, 3),
                "sim_s": 0.0, "worker_log_tail": tail})
        slot.trial = None
        if slot.restarts < MAX_RESTARTS and pending:
            slot.restarts += 1
            slot.domain = self.domains.reserve()  # a fresh domain: nothing left of the old graph can interfere
            self.spawn(slot)
            self.assign(slot, pending)

    def run(self, pending: list[TrialSpec], on_result) -> None:
        """Run every trial of ``pending``; ``on_result(record)`` after each. Sets ``abort`` (reason,
        scene, log tail) when a graph could not be brought up."""
        for slot in self.slots:
            self.spawn(slot)
        for slot in self.slots:
            self.assign(slot, pending)
        budget = wall_budget(self.trial_timeout_s)
        while any(s.trial is not None for s in self.slots) and self.abort is None:
            try:
                index, proc, event = self.events.get(timeout=1.0)
            except queue.Empty:
                for slot in self.slots:
                    if slot.trial is not None and time.monotonic() - slot.sent_at > budget:
                        self.lose(slot, f"did not answer within {budget:g} s", pending)
                continue
            slot = self.slots[index]
            if proc is not slot.proc:
                continue  # from a worker already replaced
            if event is None:
                if slot.trial is not None:
                    self.lose(slot, f"exited with code {proc.wait()}", pending)
                continue
            if event["event"] == "started":
                slot.pgids = event["pgids"]  # the worker stopped its previous graph before
            elif event["event"] == "graph":
                slot.graphs.append({k: event[k] for k in ("scene", "bringup_s", "logs")})
            elif event["event"] == "bringup_failed":
                self.abort = {"worker": index, "scene": event["scene"], "reason": event["reason"],
                              "log_tail": event["log_tail"]}
            elif event["event"] == "result":
                self.trials.append(event["trial"])
                on_result(event["trial"])
                self.assign(slot, pending)

    def close(self, grace_s: float = 20.0) -> None:
        """Stop every worker (``grace_s`` 0: at once, without waiting for its trial to end)."""
        for slot in self.slots:
            self.stop(slot, grace_s)

    def describe(self) -> list[dict]:
        return [{"worker": s.index, "domain_id": s.domain, "restarts": s.restarts, "graphs": s.graphs,
                 "log": str(s.log)} for s in self.slots]
