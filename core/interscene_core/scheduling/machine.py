"""The per-step rules of the scheduler: a pure function of (step, progress, state, time) -> decision.

Times are simulation seconds (CharacterState.time), distances world-frame metres. For the step
being executed, :func:`evaluate` applies, in this order:

1. **fall** (every action but ``recover``): the fall rule of episode_checks -> FELL;
2. **completion**: the root stays within ``success_radius`` (0.2 m, the paper's threshold; follow:
   ``arrival_radius``, 0.3 m) of the step's target for the action's dwell time (the paper: "an action ends when the overlap time of
   root and target exceeds a fixed time") -> SUCCEEDED; a wait (or tuck) succeeds after its duration
   (a tuck at once where the root is at ``seated_tuck.TUCK_BELOW_ROOT_HEIGHT`` or higher when it
   starts: a perched character rises as it is, rather than sinking while the tuck holds it); getup
   and recover count a step as inside only while the character is upright as well (head at least
   ``standing_targets.UPRIGHT_HEAD_HEIGHT`` high), so an arched pose with the root at the target
   is not a get-up; lie only while it is lying (head at most
   ``standing_targets.LYING_HEAD_CLEARANCE`` above the target), so sitting on the sofa's edge at
   the lie target is not lying down; follow only while the root's horizontal speed is at most
   ``StepRules.arrival_speed`` (0.3 m/s), so the sit or lie after it starts near rest, as both are
   trained to;
3. **stall** (sit, while ``StepRules.stall_s`` > 0): the root came no ``stall_progress`` closer
   to the target than its best mark for ``stall_s`` and is not inside -> STALLED (the runner backs
   off and tries again, expansion.retry_interaction, while it has retries left; with none left it
   sets ``stall_s`` to 0 and the step runs to its time limit);
4. **time-out**: the action's time limit passed -> TIMED_OUT;
5. **drift** (follow): the root is more than ``drift_radius`` from where its timed path says it
   should be now -> REPLAN (closed loop: the caller plans again from the current root position).

How the distance is measured, the dwell and the time limit are per action (:data:`ACTION_RULES`).
:func:`policy_silence_reason` is the separate check that the active policy still answers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..episode_checks import fall_reason
from ..humanoid import HEAD_BODY_ID
from ..seated_tuck import TUCK_BELOW_ROOT_HEIGHT, needs_tuck
from ..standing_targets import LYING_HEAD_CLEARANCE, UPRIGHT_HEAD_HEIGHT
from ..state import CharacterState
from . import codes
from .steps import ExecStep

CONTINUE, SUCCEEDED, TIMED_OUT, REPLAN, FELL, STALLED = ("continue", "succeeded", "timed_out", "replan", "fell",
                                                     "stalled")


@dataclass(frozen=True)
class StepRules:
    """Thresholds shared by all actions (m, s)."""

    success_radius: float = 0.2        # the paper's success threshold
    arrival_radius: float = 0.3        # follow: the follow policy's arrival radius (training and
                                       # evaluation) and the disc the sit policy is trained to start from
    arrival_speed: float = 0.3         # follow: m/s the root's horizontal speed must be under to count as
                                       # arrived (0: no bound), so the skill after it starts near rest,
                                       # as it is trained to
    drift_radius: float = 0.6          # follow: distance from the timed path that triggers a re-plan
    min_replan_interval_s: float = 1.0  # follow: a new path gets this long before it can be replaced
    policy_silence_s: float = 0.5      # the active policy published no PD targets this long -> lost
    policy_start_s: float = 8.0        # ... or none at all this long after it was activated (discovery
                                       # of a restarted node's endpoints takes seconds on a loaded machine)
    max_recoveries: int = 2            # falls recovered per instruction; the next one fails it
    stall_s: float = 8.0               # sit: this long without stall_progress towards the target -> stalled
    stall_progress: float = 0.05       # (0 s: never stalled, the step runs to its time limit)
    max_retries: int = 1               # stalled sits backed off from and tried again per instruction
    max_getup_retries: int = 2         # get-ups engaged again per instruction: after a time-out, or
                                       # where the next follow would start from the seat
    follow_time_factor: float = 2.0    # follow time limit = factor x path duration + margin
    follow_time_margin_s: float = 10.0
    wait_time_margin_s: float = 5.0
    tuck_before_getup: bool = True     # expansion: a tuck step before each get-up from sitting


@dataclass(frozen=True)
class StepProgress:
    """What the rules remember about the running step (sim s, m)."""

    started_at: float
    path_start_time: float | None = None   # sim time at which the current path's t = 0 is due
    inside_since: float | None = None      # when the root last entered the success radius
    best_distance: float = math.inf
    replans: int = 0
    reached_not_upright: bool = False      # getup / recover: the root was at the target, the head low
    reached_not_lying: bool = False        # lie: the root was at the target, the head high
    progress_mark: float = math.inf        # stall rule: the distance of the last stall_progress gain
    progress_mark_at: float | None = None  # ... and when it was reached (None: the step's start)
    start_root_height: float | None = None  # root height (m) at the first evaluation (rules with `needed`)

    def replanned(self, now: float) -> "StepProgress":
        return dataclasses.replace(self, path_start_time=now, replans=self.replans + 1)


@dataclass(frozen=True)
class Decision:
    verdict: str                 # CONTINUE, SUCCEEDED, STALLED, TIMED_OUT, REPLAN or FELL
    progress: StepProgress
    distance: float              # m from the root to the step's target now (nan: no target)
    code: int = codes.NONE       # codes.* for STALLED / TIMED_OUT (STEP_TIMEOUT), FELL
    reason: str = ""


def _distance_xyz(step: ExecStep, state: CharacterState) -> float:
    return float(np.linalg.norm(np.asarray(state.root_pos) - step.target))


def _distance_xy(step: ExecStep, state: CharacterState) -> float:
    return float(np.linalg.norm(np.asarray(state.root_pos)[:2] - step.target[:2]))


def _distance_height(step: ExecStep, state: CharacterState) -> float:
    return abs(float(state.root_pos[2]) - float(step.target[2]))


def _distance_none(step: ExecStep, state: CharacterState) -> float:
    return math.nan


@dataclass(frozen=True)
class ActionRule:
    """How one action is judged: distance to its target (m, nan = none), dwell (s), time limit (s)."""

    distance: Callable[[ExecStep, CharacterState], float]
    dwell_s: float
    time_limit_s: Callable[[ExecStep, StepRules], float]
    checks_fall: bool = True
    tracks_path: bool = False
    needs_upright: bool = False
    needs_lying: bool = False
    radius: str = "success_radius"  # the StepRules field that bounds "inside"
    speed_bound: str | None = None  # the StepRules field (m/s, 0 = none) the root's xy speed must be under inside
    stalls: bool = False            # the stall rule applies
    # (start root height m) -> whether the step is needed at all; not needed: it succeeds at once
    needed: Callable[[float], bool] | None = None


RECOVER_TIME_LIMIT_S = 25.0
"""s for a recover step: the floor-rise controller starts over when it falls again or its schedule
ends without lifting the character, and beside furniture a second attempt is often what stands it
up (on 256 training falls beside furniture 80 % stood within 15 s, 93 % within 25 s)."""


def _fixed(seconds: float) -> Callable[[ExecStep, StepRules], float]:
    return lambda step, rules: seconds


def _follow_limit(step: ExecStep, rules: StepRules) -> float:
    duration = step.path.duration if step.path is not None else 0.0
    return rules.follow_time_factor * duration + rules.follow_time_margin_s


def _wait_limit(step: ExecStep, rules: StepRules) -> float:
    return step.duration_s + rules.wait_time_margin_s


ACTION_RULES: dict[str, ActionRule] = {
    "sit": ActionRule(_distance_xyz, dwell_s=1.0, time_limit_s=_fixed(20.0), stalls=True),
    "lie": ActionRule(_distance_xyz, dwell_s=1.0, time_limit_s=_fixed(20.0), needs_lying=True),
    "getup": ActionRule(_distance_xyz, dwell_s=1.0, time_limit_s=_fixed(15.0), needs_upright=True),
    "follow": ActionRule(_distance_xy, dwell_s=0.3, time_limit_s=_follow_limit, tracks_path=True,
                         radius="arrival_radius", speed_bound="arrival_speed"),
    "wait": ActionRule(_distance_none, dwell_s=0.0, time_limit_s=_wait_limit),
    "tuck": ActionRule(_distance_none, dwell_s=0.0, time_limit_s=_wait_limit, needed=needs_tuck),
    "recover": ActionRule(_distance_height, dwell_s=1.0, time_limit_s=_fixed(RECOVER_TIME_LIMIT_S),
                          checks_fall=False, needs_upright=True),
}
"""Action -> rule. sit / lie / getup: 3D root distance; follow: xy distance to the path end;
recover: root height vs standing height; wait and tuck: no target (done after their duration); getup and
recover also need the head upright, lie the head down; sit may stall. Inside means within ``StepRules.success_radius`` (follow:
``arrival_radius``)."""


def head_height(state: CharacterState) -> float:
    return float(np.asarray(state.body_pos)[HEAD_BODY_ID, 2])


def horizontal_speed(state: CharacterState) -> float:
    """m/s of the root in the world xy plane."""
    return float(np.linalg.norm(np.asarray(state.root_lin_vel, dtype=float)[:2]))


def start_progress(step: ExecStep, now: float) -> StepProgress:
    """Progress of ``step`` starting at sim time ``now`` (its path, if any, starts now too)."""
    return StepProgress(started_at=now, path_start_time=now if step.path is not None else None)


def time_limit(step: ExecStep, rules: StepRules = StepRules()) -> float:
    return ACTION_RULES[step.action].time_limit_s(step, rules)


def path_deviation(step: ExecStep, progress: StepProgress, state: CharacterState, now: float) -> float:
    """m between the root (xy) and the path's position due at ``now``; nan without a path."""
    if step.path is None or progress.path_start_time is None:
        return math.nan
    due = step.path.position_at(now - progress.path_start_time)
    return float(np.linalg.norm(np.asarray(state.root_pos)[:2] - due))


def evaluate(step: ExecStep, progress: StepProgress, state: CharacterState, now: float,
             rules: StepRules = StepRules()) -> Decision:
    """The verdict on ``step`` at sim time ``now`` given the character ``state`` (see module doc)."""
    rule = ACTION_RULES[step.action]
    if rule.needed is not None:
        if progress.start_root_height is None:
            progress = dataclasses.replace(progress, start_root_height=float(np.asarray(state.root_pos)[2]))
        if not rule.needed(progress.start_root_height):
            return Decision(SUCCEEDED, progress, math.nan, reason=f"{step.describe()}: not needed (seated root "
                            f"{progress.start_root_height:.2f} m, at least {TUCK_BELOW_ROOT_HEIGHT:g} m)")
    if rule.checks_fall:
        reason = fall_reason(state)
        if reason:
            return Decision(FELL, progress, rule.distance(step, state), codes.FELL, f"{step.describe()}: {reason}")
    distance = rule.distance(step, state)
    inside_since = progress.inside_since
    radius = getattr(rules, rule.radius)
    if not math.isnan(distance):
        inside = distance <= radius
        if inside and rule.needs_upright and head_height(state) < UPRIGHT_HEAD_HEIGHT:
            inside = False
            progress = dataclasses.replace(progress, reached_not_upright=True)
        if inside and rule.needs_lying and head_height(state) > step.target[2] + LYING_HEAD_CLEARANCE:
            inside = False
            progress = dataclasses.replace(progress, reached_not_lying=True)
        if inside and rule.speed_bound is not None and getattr(rules, rule.speed_bound) > 0:
            inside = horizontal_speed(state) <= getattr(rules, rule.speed_bound)
        inside_since = (inside_since if inside_since is not None else now) if inside else None
        progress = dataclasses.replace(progress, inside_since=inside_since,
                                       best_distance=min(progress.best_distance, distance))
    elapsed = now - progress.started_at
    if math.isnan(distance):
        if elapsed >= step.duration_s - 1e-9:
            return Decision(SUCCEEDED, progress, distance, reason=f"{step.describe()}: held for {elapsed:.2f} s")
    elif inside_since is not None and now - inside_since >= rule.dwell_s - 1e-9:
        return Decision(SUCCEEDED, progress, distance, reason=f"{step.describe()}: within "
                        f"{radius:g} m of the target for {now - inside_since:.2f} s "
                        f"after {elapsed:.2f} s (error {distance:.3f} m)")
    if rule.stalls and not math.isnan(distance):
        progress, stalled = _stall_check(progress, distance, now, inside_since is not None, rules)
        if stalled:
            return Decision(STALLED, progress, distance, codes.STEP_TIMEOUT,
                            f"{step.describe()}: stalled: not {rules.stall_progress * 100:g} cm closer to the "
                            f"target in {rules.stall_s:g} s (closest {progress.best_distance:.2f} m, now "
                            f"{distance:.2f} m, after {elapsed:.1f} s)")
    limit = rule.time_limit_s(step, rules)
    if elapsed > limit:
        closest = "" if math.isnan(distance) else f" (closest {progress.best_distance:.2f} m, now {distance:.2f} m)"
        if progress.reached_not_upright:
            closest += f"; the root reached the target only with the head below {UPRIGHT_HEAD_HEIGHT:.2f} m (not upright)"
        if progress.reached_not_lying:
            closest += (f"; the root reached the target only with the head more than {LYING_HEAD_CLEARANCE:.2f} m "
                        "above it (not lying)")
        return Decision(TIMED_OUT, progress, distance, codes.STEP_TIMEOUT,
                        f"{step.describe()}: not done after {limit:.1f} s{closest}")
    if rule.tracks_path and step.path is not None:
        deviation = path_deviation(step, progress, state, now)
        settled = now - progress.path_start_time >= rules.min_replan_interval_s - 1e-9
        if deviation > rules.drift_radius and settled:
            return Decision(REPLAN, progress, distance, reason=f"{step.describe()}: root {deviation:.2f} m from "
                            f"its timed path (> {rules.drift_radius:g} m): re-planning")
    return Decision(CONTINUE, progress, distance)


def _stall_check(progress: StepProgress, distance: float, now: float, inside: bool,
                 rules: StepRules) -> tuple[StepProgress, bool]:
    """(progress with the stall mark moved, stalled?): the mark moves to ``distance`` whenever
    that is ``stall_progress`` below it; stalled once the mark is older than ``stall_s`` outside
    the radius."""
    if distance <= progress.progress_mark - rules.stall_progress:
        return dataclasses.replace(progress, progress_mark=distance, progress_mark_at=now), False
    mark_at = progress.started_at if progress.progress_mark_at is None else progress.progress_mark_at
    return progress, rules.stall_s > 0 and not inside and now - mark_at > rules.stall_s


def policy_silence_reason(skill: str, last_target_time: float | None, active_since: float, now: float,
                          rules: StepRules = StepRules()) -> str:
    """"" while the active ``skill`` answers, else why it counts as lost: no PD target from it for
    more than ``policy_silence_s`` of sim time since its last one, or none at all for
    ``policy_start_s`` since it was activated (a restarted node's publisher must be discovered first).
    Times are sim s; targets stamped before ``active_since`` do not count."""
    started = last_target_time is not None and last_target_time >= active_since
    if started:
        reference, limit = last_target_time, rules.policy_silence_s
    else:
        reference, limit = active_since, rules.policy_start_s
    silent = now - reference
    if silent > limit:
        since = "since its last one" if started else "since it was activated"
        return (f"policy '{skill}' published no PD targets for {silent:.2f} s of simulation time {since} "
                f"(> {limit:g} s)")
    return ""
