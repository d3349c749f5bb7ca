"""Typed training configuration: nested dataclasses with help text, command line and JSON.

Every leaf field is made with `interscene_core.config.option` (default + help [+ choices]). A nested
section is a field whose default is a dataclass instance; on the command line its leaves are
spelled ``--section.field`` (``--ppo.learning-rate 1e-4``), in JSON they nest as objects.
Units: seconds, metres, radians unless a help text says otherwise.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

from interscene_core.config import option


def section(factory):
    """A nested config section (a dataclass with its own defaults)."""
    return field(default_factory=factory)


@dataclass
class EnvConfig:
    """The vectorised MuJoCo environment."""

    num_envs: int = option(256, "parallel simulations")
    num_threads: int = option(2, "worker threads stepping the simulations (mj_step releases the GIL)")
    episode_seconds: float = option(10.0, "episode length before a time-out (paper: 10 s train, 20 s eval)")
    fall_height: float = option(0.20, "a body other than the feet below this height (m) is a fall")
    head_fall_height: float = option(0.30, "the head below this height (m) is a fall")
    fall_grace_steps: int = option(2, "control steps after a reset during which falls are not checked")
    disc_frames: int = option(10, "discriminator frames stacked per sample (released sit code: 10)")


METRIC_CHOICES = ("success", "finished", "held")
"""What a backplay frontier success is (`tasks/backplay.py`)."""
GETUP_REWARD_CHOICES = ("near", "stand_up", "upright", "near_upright")
"""The get-up reward kinds (`tasks/getup.py`, `getup_reward`): the seated get-up, getup_lying and
getup_floor share them."""


@dataclass
class BackplayConfig:
    """Reference-state starts from clip frames and the backplay curriculum over them (the sit, lie
    and get-up tasks; `tasks/backplay.py`)."""

    rsi_phase_weights: str = option("", "clip frames by phase for RSI, e.g. 'turn:1,sit_down:2,seated:1' "
                                        "(phases not named are left out); empty: uniform over all frames")
    backplay_window: float = option(0.0, "backplay (reverse curriculum over the clips): RSI only from frames "
                                         "at most this many seconds before the backplay phase begins, the "
                                         "window widening as its frontier succeeds; 0 = off")
    backplay_phase: str = option("sit_down", "backplay: the clip phase whose first frame has lead time 0")
    backplay_step: float = option(0.25, "backplay: seconds the window widens by; also the frontier band's width")
    backplay_success: float = option(0.5, "backplay: frontier success rate that widens the window")
    backplay_metric: str = option("success", "backplay: what a frontier success is: 'success' (the root came "
                                             "within the success radius), 'finished' (ended early by IET) or "
                                             "'held' (get-up tasks: 1 s upright at the target without a break)",
                                  choices=METRIC_CHOICES)
    backplay_episodes: int = option(200, "backplay: frontier episodes per widening decision")
    backplay_frontier_share: float = option(0.5, "backplay: share of RSI starts drawn from the frontier band")


@dataclass
class ObjectCurriculumConfig:
    """Prioritised objects (training only): the sit and lie tasks' standing starts
    (`tasks/object_curriculum.py`), the get-ups' database starts (`tasks/database_curriculum.py`)."""

    object_curriculum: float = option(0.0, "share of the starts whose object is drawn by failure (weight 1 - "
                                           "the object's recent success rate + 0.05; sit and lie: standing "
                                           "starts, success = the root reached the target; get-ups: database "
                                           "starts, then a uniform row of the object, success = the stand "
                                           "held), the rest uniformly; 0 = uniform; training only")
    object_curriculum_decay: float = option(0.9, "object curriculum: factor on an object's counts at each of its "
                                                 "episodes (a window of ~1 / (1 - decay) episodes)")


@dataclass
class AssistConfig:
    """Assisted rising for the get-up tasks (training only; `tasks/assist.py`)."""

    assist: float = option(0.0, "assisted rising (training only, tasks/assist.py): start strength of a force "
                                "pulling the root towards the target, as a share of the body weight; 0 = off")
    assist_saturation: float = option(0.3, "assist: distance (m) beyond which the force has its full strength "
                                           "(linear to 0 at the target)")
    assist_decay: float = option(0.9, "assist: factor on the strength whenever the held share reaches "
                                      "assist_success")
    assist_success: float = option(0.6, "assist: share of ended helped episodes that held the stand "
                                        "(assist_hold_steps upright within the radius without a break) that "
                                        "weakens the assist")
    assist_episodes: int = option(200, "assist: ended episodes per decision")
    assist_hold_steps: int = option(30, "assist: consecutive upright steps within the radius that count as held")
    assist_floor: float = option(0.02, "assist: strength under which it is switched off for good")
    assist_probability: float = option(1.0, "assist: share of training episodes assisted (drawn per episode; "
                                            "the policy is not told which)")
    assist_seconds: float = option(0.0, "assist: seconds from the episode start during which an assisted "
                                        "episode is helped (the rest it stands alone); 0 = the whole episode")
    assist_below_height: float = option(0.0, "assist: only episodes starting with the root lower than this (m) "
                                             "are helped; 0 = all (the held share counts helped episodes)")


@dataclass
class SitTaskConfig(BackplayConfig, ObjectCurriculumConfig):
    """The sit task: move the root onto a target above the seat centre."""

    categories: str = option("chair,stool,sofa", "comma-separated furniture categories to sit on")
    num_objects: int = option(64, "procedural objects per 'procedural' entry of --sit.furniture")
    furniture: str = option("procedural", "furniture to train / evaluate on: comma-separated 'procedural', "
                                          "'library' (the library's items of the split), 'lib:<item id>', "
                                          "'<category>:<mesh file>' (see furniture_sets.py)")
    min_distance: float = option(1.0, "closest character start to the object origin (m)")
    max_distance: float = option(5.0, "farthest character start to the object origin (m)")
    clearance: float = option(0.3, "minimum start distance (m) from the object's footprint")
    approach_share: float = option(0.0, "share of the non-RSI starts near the object's approach point "
                                        "(where the scheduler's follow step hands over) instead of the ring")
    approach_radius: float = option(0.3, "approach starts: uniform over a disc of this radius (m) around "
                                         "the approach point")
    approach_heading_deg: float = option(45.0, "approach starts: heading within +- this angle (deg) of "
                                               "facing the target")
    rsi_probability: float = option(0.5, "share of resets from a sit clip frame (needs sit clips)")
    iet_steps: int = option(30, "interaction early termination: steps within iet_radius that end an "
                                "episode (0 = off; paper best 30, release 60)")
    iet_radius: float = option(0.2, "root-target distance (m) counted by IET and by success")
    target_speed: float = option(1.5, "speed (m/s) towards the object rewarded by the far term")
    near_distance_sq: float = option(0.5, "squared xy distance (m^2) under which the far reward is 1")


@dataclass
class LieTaskConfig(SitTaskConfig, AssistConfig):
    """The lie task: move the root onto the lie target of a sofa or bed, the head down at its height."""

    categories: str = option("sofa,bed", "comma-separated furniture categories to lie on")
    furniture: str = option("procedural", "furniture to train / evaluate on (as --sit.furniture)")
    rsi_probability: float = option(0.5, "share of resets from a lie clip frame (needs lie clips)")
    demo_kinds: str = option("lie", "clip kinds used as demonstrations (replaces --amp.demo-kinds)")
    seated_database: str = option("", "seated-pose database (stem, sample-seated) whose states on sofas and "
                                      "beds replace the standing starts (lying down from sitting: the "
                                      "scheduler's lie step follows a sit step); empty: standing starts")
    seated_test_database: str = option("data/seated/test", "the seated database of evaluation (test "
                                                           "furniture) when --lie.seated-database is set")
    seated_max_depth: float = option(0.0, "training only: seated-database starts only on sofas at most this "
                                          "deep (m, the sofa's 'depth'; beds and deeper sofas left out), e.g. "
                                          "those where reclining against the backrest does not lie; 0 = all")
    target: str = option("object", "the root target: 'object' (the object's lie target, where the lie clips "
                                   "lie) or 'step' (where the scheduler's lie step aims: a bed's sit target, "
                                   "0.10 m in front of a sofa's lie target; interscene_core.lie_step_target; "
                                   "eval uses it)", choices=("object", "step"))
    iet_lying: bool = option(True, "IET counts only steps with the head lying as well (at most "
                                   "standing_targets.LYING_HEAD_CLEARANCE above the target)")
    head_goal: str = option("height", "the near term's head goal: 'height' (the paper: the head at the "
                                      "target's height) or 'along' (also LYING_HEAD_REACH from the pelvis "
                                      "along the lying axis, as the lie clips lie: head to -x on a bed, the "
                                      "nearer of +y / -y on a sofa)", choices=("height", "along"))
    assist: float = option(0.0, "assisted lying (training only, tasks/lie_assist.py): start strength of a force "
                                "on the torso pulling it towards where it lies along the sofa or bed, as a "
                                "share of the body weight; only seated-database starts are helped; 0 = off")
    assist_success: float = option(0.6, "assist: share of ended helped episodes that held lying "
                                        "(assist_hold_steps lying steps at the target without a break) that "
                                        "weakens the assist")
    assist_hold_steps: int = option(30, "assist: consecutive lying steps at the target that count as held")
    assist_below_height: float = option(0.0, "not used by the lie task (must stay 0)")
    backplay_phase: str = option("lying", "backplay: the clip phase whose first frame has lead time 0")
    backplay_metric: str = option("finished", "backplay: what a frontier success is ('finished': IET, lying "
                                              "at the target with --lie.iet-lying)",
                                  choices=METRIC_CHOICES)


@dataclass
class ReachTaskConfig:
    """A small location task (tests, smoke runs): bring the root to a nearby 3D point."""

    min_offset: float = option(0.2, "smallest horizontal target offset from the start root (m)")
    max_offset: float = option(0.5, "largest horizontal target offset from the start root (m)")
    min_height: float = option(0.55, "lowest target root height (m)")
    max_height: float = option(0.85, "highest target root height (m)")
    radius: float = option(0.1, "distance (m) counted as reached (success)")


@dataclass
class FollowTaskConfig:
    """The trajectory-following task: keep the root on a timed xy path (no furniture)."""

    rsi_probability: float = option(0.5, "share of resets from a locomotion clip frame (needs locomotion "
                                          "clips; the rest stand in the default pose)")
    rsi_max_speed: float = option(2.0, "locomotion clips whose mean root speed (m/s) is above this are no "
                                       "start states (they stay demos)")
    min_speed: float = option(0.5, "slowest walking speed of a generated trajectory (m/s)")
    max_speed: float = option(1.5, "fastest walking speed of a generated trajectory (m/s)")
    acceleration: float = option(1.5, "speed changes ramp at this rate (m/s^2; shortened to fit a segment)")
    min_segment: float = option(1.0, "shortest piece of a generated trajectory (s)")
    max_segment: float = option(3.0, "longest piece of a generated trajectory (s)")
    max_turn_rate: float = option(2.0, "largest smooth heading change within a piece (rad/s)")
    straight_probability: float = option(0.3, "share of pieces without smooth turning")
    speed_change_probability: float = option(0.3, "share of pieces (after the first) with a new speed")
    stop_probability: float = option(0.1, "share of pieces standing still (speed 0)")
    sharp_turn_probability: float = option(0.05, "share of pieces (after the first) starting with a sharp "
                                                 "turn (a heading jump)")
    min_sharp_turn: float = option(0.8, "smallest sharp turn (rad)")
    max_sharp_turn: float = option(2.4, "largest sharp turn (rad)")
    polyline_probability: float = option(0.25, "share of trajectories that are planner-like polylines "
                                               "(straight segments, corners, corner slow-down)")
    polyline_max_corners: int = option(3, "most corners of a polyline trajectory")
    polyline_min_length: float = option(1.0, "shortest polyline segment (m)")
    polyline_max_length: float = option(4.0, "longest polyline segment (m)")
    polyline_max_corner: float = option(2.4, "largest heading change at a polyline corner (rad)")
    max_distance: float = option(1.0, "end the episode like a fall (no bootstrap) when the root is farther "
                                      "than this (m, xy) from the trajectory's current point (off in eval)")
    success_radius: float = option(0.3, "xy distance (m) to the final point that counts as arrived (eval)")
    eval_settle_seconds: float = option(2.0, "evaluation: the trajectory holds its final point for the last "
                                             "this many seconds of the episode")
    demo_kinds: str = option("locomotion,idle", "clip kinds used as demonstrations for this task (replaces "
                                                "--amp.demo-kinds; no object conditioning)")
    standing_demo: bool = option(True, "add a kinematic standing clip to the demos (the clip folder has no "
                                       "idle clips; stops and path ends need one)")


@dataclass
class GetupRewardConfig:
    """The reward of the get-up tasks (seated, from lying, from the floor; `tasks/getup.py`,
    `getup_reward`, and `tasks/rise_shaping.py`)."""

    reward: str = option("stand_up", "near: exp(-10 d^2) of the root only (the paper's seated get-up); "
                                     "stand_up: r^G, root + feet + head height terms (the paper's get-up "
                                     "from lying), which scores an arched pose against a backrest lower; "
                                     "upright: r^G with the root term gated by the head height; "
                                     "near_upright: the near term gated by the head height (sitting, "
                                     "lying and kneeling earn ~0)",
                         choices=GETUP_REWARD_CHOICES)
    rise_shaping: float = option(0.0, "weight (1/m) of the potential-based shaping towards a balanced rise "
                                      "(tasks/rise_shaping.py): pays for moving the CoM over the feet and "
                                      "the root up to the target height; 0 = off")


@dataclass
class GetupTaskConfig(GetupRewardConfig, BackplayConfig, AssistConfig, ObjectCurriculumConfig):
    """The get-up task: from a seated state, stand at the point in front of the seat."""

    rsi_probability: float = option(0.0, "share of training resets from a get-up clip frame with its object "
                                         "(the rest from the database); needs get-up clips")
    rsi_phase_weights: str = option("seated:1,stand_up:1", "get-up clip frames by phase for RSI (as for "
                                                           "sit; the walk away is left out)")
    backplay_phase: str = option("walk", "backplay: the clip phase whose first frame has lead time 0 (the "
                                         "get-up clips stand up, then walk off)")
    backplay_metric: str = option("finished", "backplay: what a frontier success is ('finished': IET, "
                                              "upright at the target with --getup.iet-upright)",
                                  choices=METRIC_CHOICES)

    database: str = option("data/seated/train", "seated-pose database (stem) the training episodes start from")
    test_database: str = option("data/seated/test", "seated-pose database (stem) for evaluation (test furniture)")
    iet_steps: int = option(30, "interaction early termination: steps within iet_radius that end the episode "
                                "as finished (0 = off)")
    iet_radius: float = option(0.2, "distance (m) root-target counted as reached (IET and success)")
    iet_upright: bool = option(True, "IET counts only steps with the head upright as well (at least "
                                     "standing_targets.UPRIGHT_HEAD_HEIGHT high)")
    demo_kinds: str = option("getup", "clip kinds used as demonstrations (replaces --amp.demo-kinds)")
    target: str = option("feet", "feet: stand above the start state's feet (standing_targets."
                                 "feet_standing_points, what the scheduler's getup step from sitting "
                                 "carries); front: a fixed point 0.25 m in front of the front face "
                                 "(standing_targets.standing_points, the first get-up checkpoints)",
                         choices=("feet", "front"))
    max_start_feet_height: float = option(0.0, "training starts only from database states whose feet (mean "
                                               "body-origin height, m) are at most this high, leaving out sitting "
                                               "with the legs stretched out on a deep seat; 0 = every state "
                                               "(evaluation always uses the whole test database)")
    start_dof_noise: float = option(0.0, "training only (eval --start-dof-noise: a diagnostic): standard deviation "
                                         "(rad) of Gaussian noise on the hinge angles of database starts "
                                         "(tasks/start_noise.py); 0 = as stored; negative values are refused")
    start_lift: float = option(0.0, "training only (eval --start-lift: a diagnostic): database starts are raised by "
                                    "up to this much (m, uniform) so that perturbed limbs settle onto the seat")


@dataclass
class GetupLyingTaskConfig(GetupTaskConfig):
    """The getup_lying task: from a lying state on a sofa or bed, stand at the point in front of it."""

    database: str = option("data/lying/train", "lying-pose database (stem; sample-seated --posture lie) the "
                                                "training episodes start from")
    test_database: str = option("data/lying/test", "lying-pose database (stem) for evaluation (test furniture)")
    demo_kinds: str = option("getup_lying", "clip kinds used as demonstrations (replaces --amp.demo-kinds)")
    rsi_probability: float = option(0.0, "share of training resets from a getup_lying clip frame with its "
                                         "object (the rest from the database); needs getup_lying clips")
    rsi_phase_weights: str = option("lying:1,sit_up:1,stand_up:1", "getup_lying clip frames by phase for RSI "
                                                                   "(the walk away is left out)")
    target: str = option("front", "front: 0.25 m in front of the front face, level with the lie target "
                                  "(the scheduler's getup step from lying); feet: above the start state's "
                                  "feet, as from sitting", choices=("feet", "front"))


@dataclass
class GetupFloorTaskConfig(GetupRewardConfig, BackplayConfig, AssistConfig):
    """The getup_floor task (fall recovery): from a fallen state, stand up where the character lies."""

    clip_start_probability: float = option(0.3, "share of training resets from a getup_floor clip frame (the "
                                                "rest from generated fallen states)")
    clip_start_seconds: float = option(0.5, "clip starts take a frame from the first this many seconds of the "
                                            "clip (<= 0: the whole clip, e.g. with backplay)")
    rsi_phase_weights: str = option("", "clip frames by phase ('getup', 'standing': from the first frame with "
                                        "the root within iet_radius of the standing height, and the head "
                                        "upright with standing_phase_upright); empty: uniform")
    standing_phase_upright: bool = option(False, "the clips' 'standing' phase also needs the head at least "
                                                 "UPRIGHT_HEAD_HEIGHT (1.2 m) high, the held rule's upright "
                                                 "test, so a crouch with the root that high is still 'getup'")
    backplay_phase: str = option("standing", "backplay: the clip phase whose first frame has lead time 0",
                                 choices=("getup", "standing"))
    backplay_metric: str = option("finished", "backplay: what a frontier success is ('finished': IET, the root "
                                              "height near the standing height for iet_steps steps)",
                                  choices=METRIC_CHOICES)
    fallen_states: int = option(512, "fallen states generated (and cached) per task instance")
    fallen_seed: int = option(0, "seed of the fallen-state generation (the split is mixed in)")
    push_min_speed: float = option(1.0, "slowest horizontal push (root velocity, m/s) that topples the standing pose")
    push_max_speed: float = option(3.0, "fastest push (m/s)")
    pose_noise: float = option(0.4, "std (rad) of the random PD targets held while falling")
    fall_seconds: float = option(1.5, "s of falling under random PD targets (redrawn every 0.5 s)")
    settle_seconds: float = option(1.5, "s holding the reached pose before the checks")
    max_fallen_height: float = option(0.3, "a generated state counts as fallen when a body other than the feet is "
                                           "below this height (m)")
    max_root_speed: float = option(0.1, "a generated state counts as still below this root speed (m/s)")
    max_dof_speed: float = option(1.0, "... and below this fastest hinge speed (rad/s)")
    iet_steps: int = option(30, "interaction early termination: steps with the root height within iet_radius of "
                                "the standing height that end the episode as finished (0 = off)")
    iet_radius: float = option(0.2, "root-height error (m) counted as standing (IET and success; the "
                                    "scheduler's recover rule)")
    root_height_only: bool = option(False, "the root term of the reward measures the height error only (the "
                                           "scheduler's rule) instead of the 3D distance to the standing "
                                           "point above where the character fell")
    demo_kinds: str = option("getup_floor,locomotion,idle", "clip kinds used as demonstrations (replaces "
                                                            "--amp.demo-kinds; no object conditioning)")
    standing_demo: bool = option(True, "add the kinematic standing clip to the demos (the end of a recovery)")
    tracking_weight: float = option(0.0, "clip tracking (training only, tasks/clip_tracking.py): weight of the "
                                         "DeepMimic-style imitation term in the reward of episodes that track a "
                                         "getup_floor clip (clip starts; fallen starts with tracking_fallen); "
                                         "0 = off")
    tracking_fail_height: float = option(0.0, "clip tracking: a tracked episode fails when the RMS body-height "
                                              "error against its clip frame exceeds this (m; 0 = never)")
    tracking_fallen: bool = option(False, "clip tracking: generated fallen starts track the clip lying the same "
                                          "way up (face up / face down) from its first frame")
    tracking_stabilise: float = option(0.0, "clip stabiliser (training only, tasks/clip_stabiliser.py): start "
                                            "strength of a torque and horizontal force keeping the pelvis of "
                                            "clip starts on their clip's orientation and xy (1 = the gains that "
                                            "stand the face-down clip open-loop); decays like the assist "
                                            "(assist_decay, assist_success, ...); 0 = off")


@dataclass
class NetworkConfig:
    """MLP sizes (ReLU); the paper uses (1024, 512) for all three networks."""

    actor: str = option("512,256", "actor hidden layer sizes")
    critic: str = option("512,256", "critic hidden layer sizes")
    discriminator: str = option("512,256", "discriminator hidden layer sizes")
    log_std: float = option(-3.9, "fixed log standard deviation of the Gaussian policy (std 0.02; the paper's "
                                  "-2.9, std 0.055, did not learn to balance here: docs/training.md)")
    standing_init: bool = option(True, "start the actor's mean at the standing pose's action (its output "
                                       "bias) instead of 0, which targets 80 deg knees and falls in ~1 s")


@dataclass
class PPOConfig:
    """Proximal policy optimisation (rl_games-style, as in the released sit code)."""

    horizon: int = option(32, "control steps per env per iteration")
    learning_rate: float = option(5e-5, "Adam learning rate of actor and critic (paper: 2e-5); "
                                         "the start value when kl_target is set")
    kl_target: float = option(0.0, "adaptive learning rate (rl_games' schedule): after each "
                                   "minibatch / 1.5 when the approximate KL to the rollout's policy "
                                   "exceeds 2 kl_target, x 1.5 below kl_target / 2; 0 = constant")
    gamma: float = option(0.99, "discount")
    gae_lambda: float = option(0.95, "GAE lambda")
    clip: float = option(0.2, "ratio clip of the surrogate and of the value update")
    critic_coef: float = option(5.0, "critic loss weight")
    bounds_coef: float = option(10.0, "weight of the penalty on action means beyond +-1")
    minibatch: int = option(4096, "samples per minibatch (paper: 16384 of 131072)")
    epochs: int = option(4, "passes over each rollout (paper: 6)")
    max_grad_norm: float = option(1.0, "gradient norm clip (0 = off)")
    actor_freeze_iterations: int = option(0, "the first this many iterations of a run update the critic (and "
                                             "the discriminator) only, e.g. to fit a fresh critic to an actor "
                                             "from --actor-from before PPO moves it")
    freeze_obs_norm: bool = option(False, "keep the policy's observation normaliser as the run starts (a "
                                          "resume: the checkpoint's; --actor-from / --transfer-from: the "
                                          "source's, new goal slices from the warm-up) instead of folding "
                                          "every rollout into it, to fine-tune a policy on new starts "
                                          "without moving its inputs")
    task_weight: float = option(0.5, "weight of the task reward")
    style_weight: float = option(0.5, "weight of the discriminator (style) reward; 0 disables AMP")


@dataclass
class AMPConfig:
    """The adversarial motion prior's discriminator."""

    learning_rate: float = option(5e-5, "Adam learning rate of the discriminator")
    minibatch: int = option(512, "negative (agent + replay) samples per discriminator step, as many demos")
    logit_reg: float = option(0.01, "L2 weight on the output layer's weights")
    grad_penalty: float = option(5.0, "gradient penalty weight on demo inputs")
    grad_penalty_every: int = option(2, "compute the (costly) gradient penalty every k-th minibatch; "
                                         "its weight is scaled by k to keep the average")
    weight_decay: float = option(1e-4, "L2 weight on all discriminator weights (a loss term)")
    replay_size: int = option(100_000, "replay buffer of past agent samples (float16)")
    replay_share: float = option(0.5, "share of the negative samples taken from the replay buffer")
    replay_keep: float = option(0.1, "share of each rollout's agent samples kept in the replay buffer")
    demo_kinds: str = option("sit,locomotion,idle", "comma-separated clip kinds used as demonstrations")
    reward_scale: float = option(2.0, "style reward = -log(max(1 - D, 1e-4)) * scale")
    object_conditioning: bool = option(True, "feed the target object's state to the discriminator "
                                             "(paper); falls back to off if the demos have no object")


@dataclass
class ValidationConfig:
    """Deterministic evaluation of a run's own checkpoints while it trains (validation.py): the `eval`
    command's protocol on the same held-out trials every time, so that a checkpoint can be chosen by
    what it does there, not by the training share of its stochastic episodes."""

    every: int = option(0, "validate every k-th checkpoint (0 = off); the best so far is kept in <run>/best")
    trials: int = option(256, "trials per validation (one per environment; eval --trials)")
    seed: int = option(0, "seed of the validation trials (eval --seeds; the same trials every time)")
    starts: str = option("ring", "sit / lie: where trials start (eval --starts)", ("ring", "approach", "seated"))
    database: str = option("", "start database of the get-ups, and of lie with seated starts (eval --database; "
                               "'' = the task's default test database)")
    furniture: str = option("procedural", "furniture list (eval --furniture)")
    episode_seconds: float = option(20.0, "seconds per trial (eval --episode-seconds)")
    num_threads: int = option(0, "environment threads of the validation (0 = env.num_threads)")


@dataclass
class TrainConfig:
    """Everything one training run needs; saved as JSON in the run directory."""

    task: str = option("sit", "task to train (see interscene_training.tasks)")
    seed: int = option(0, "seed of numpy, torch and the environments")
    device: str = option("cpu", "learner device (cpu or cuda); environments always run on CPU")
    torch_threads: int = option(2, "torch intra-op threads")
    bf16: bool = option(False, "bfloat16 autocast for the critic and discriminator (the actor stays "
                               "float32); fast on CPUs with AMX/AVX512-BF16, ignored with a warning where "
                               "a probe finds bfloat16 emulated (precision.py)")
    max_env_steps: int = option(0, "stop after this many env steps (0 = no limit)")
    max_minutes: float = option(0.0, "stop after this much wall time (0 = no limit)")
    checkpoint_minutes: float = option(5.0, "wall time between checkpoints")
    log_every: int = option(1, "iterations between TensorBoard/console log lines")
    motions: str = option("data/motions/clips", "folder of prepared motion clips ('' = none)")
    init_from: str = option("", "start a new run from the latest checkpoint of this run directory "
                                "or run snapshot (`snapshot`) "
                                "(weights, normalisers, optimiser moments, counters) with this "
                                "run's learner options, e.g. other learning rates, minibatches or "
                                "action noise (net.log_std); networks and observations must match")
    transfer_from: str = option("", "start a new run of this task from the latest checkpoint of "
                                    "another task's run directory: actor, critic and discriminator "
                                    "weights where their inputs are shared (the character state, "
                                    "the stacked frames), new goal inputs at zero; hidden sizes "
                                    "must match (see transfer.py)")
    actor_from: str = option("", "start a new run's actor and observation statistics from an exported "
                                 "policy (policy.json), e.g. a committed policies/<skill>/: the critic and "
                                 "the discriminator start afresh (see --ppo.actor-freeze-iterations); "
                                 "new goal inputs at zero; hidden sizes must match (see transfer.py)")
    env: EnvConfig = section(EnvConfig)
    sit: SitTaskConfig = section(SitTaskConfig)
    reach: ReachTaskConfig = section(ReachTaskConfig)
    follow: FollowTaskConfig = section(FollowTaskConfig)
    getup: GetupTaskConfig = section(GetupTaskConfig)
    lie: LieTaskConfig = section(LieTaskConfig)
    getup_lying: GetupLyingTaskConfig = section(GetupLyingTaskConfig)
    getup_floor: GetupFloorTaskConfig = section(GetupFloorTaskConfig)
    net: NetworkConfig = section(NetworkConfig)
    ppo: PPOConfig = section(PPOConfig)
    amp: AMPConfig = section(AMPConfig)
    validation: ValidationConfig = section(ValidationConfig)


RESUME_OVERRIDABLE = frozenset({
    "device", "torch_threads", "max_env_steps", "max_minutes", "checkpoint_minutes", "log_every",
    "env.num_threads",
} | {f"validation.{f.name}" for f in dataclasses.fields(ValidationConfig)})
"""Fields that may differ between a saved run and the command line that resumes it."""

INIT_FROM_MUST_MATCH = frozenset({"task", "env.disc_frames", "amp.object_conditioning"})
"""With every `net.*` field: what a run started with --init-from must share with its source."""

INIT_FROM_MAY_CHANGE = frozenset({"net.log_std"})
"""`net.*` fields that shape no network: a run started with --init-from uses its own value."""


def hidden_sizes(text: str) -> tuple[int, ...]:
    """'512,256' -> (512, 256)."""
    sizes = tuple(int(x) for x in text.split(",") if x.strip())
    if not sizes or min(sizes) <= 0:
        raise ValueError(f"hidden layer sizes must be positive integers, got {text!r}")
    return sizes


def _is_section(f: dataclasses.Field) -> bool:
    return f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory)


def add_config_arguments(parser: argparse.ArgumentParser, cls: type, prefix: str = "") -> None:
    """Add one ``--[section.]name`` option per leaf field of `cls` (dest = dotted path)."""
    for f in dataclasses.fields(cls):
        if _is_section(f):
            add_config_arguments(parser, f.default_factory, prefix + f.name + ".")
            continue
        dest = prefix + f.name
        flag = "--" + prefix + f.name.replace("_", "-")
        kind = type(f.default)
        help_text = f.metadata.get("help", "")
        if kind is bool:
            parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=f"{help_text} (default {f.default})")
        else:
            parser.add_argument(flag, dest=dest, type=kind, default=argparse.SUPPRESS,
                                choices=f.metadata.get("choices"),
                                help=f"{help_text} (default {f.default})")


def overrides_from_args(namespace: argparse.Namespace) -> dict[str, Any]:
    """The dotted config paths given on the command line and their values."""
    return {k: v for k, v in vars(namespace).items() if "." in k or k in _TOP_LEVEL}


_TOP_LEVEL = frozenset(f.name for f in dataclasses.fields(TrainConfig))


def apply_overrides(config: Any, overrides: dict[str, Any]) -> Any:
    """A copy of `config` with dotted-path values replaced; KeyError for an unknown path."""
    config = config_from_dict(type(config), config_to_dict(config))
    for path, value in overrides.items():
        *sections, name = path.split(".")
        target = config
        for s in sections:
            target = getattr(target, s)
        if not hasattr(target, name):
            raise KeyError(f"unknown config field {path!r}")
        setattr(target, name, value)
    return config


def config_to_dict(config: Any) -> dict:
    return dataclasses.asdict(config)


def upgrade_saved_config(data: dict) -> dict:
    """A run's saved config (`config_to_dict` output) written before a default changed, completed
    with the values that run was trained with: get-up runs without ``reward`` trained on r_near
    ("near", seated) or r^G ("stand_up", lying), with IET counting every step in the radius; get-up
    runs without ``target`` stood at the fixed point in front of the seat ("front")."""
    data = copy.deepcopy(data)
    for section, reward in (("getup", "near"), ("getup_lying", "stand_up")):
        values = data.get(section)
        if isinstance(values, dict) and "reward" not in values:
            values.update(reward=reward, iet_upright=False)
        if isinstance(values, dict) and "target" not in values:
            values.update(target="front")
    return data


def config_from_dict(cls: type, data: dict) -> Any:
    """Rebuild `cls` from `config_to_dict` output; unknown keys raise ValueError naming them."""
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown config keys {unknown}")
    kwargs = {}
    for name, value in data.items():
        f = known[name]
        kwargs[name] = config_from_dict(f.default_factory, value) if _is_section(f) else value
    return cls(**kwargs)


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """Dotted path -> leaf value (for diffs and TensorBoard hparams)."""
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, prefix + f.name + "."))
        else:
            out[prefix + f.name] = value
    return out
