"""Task sequencing: which sub-task runs, and why it changed (the paper, Section 3.3 and
Figure 2; thresholds as in the team's skill manipulate_wp).

States and transitions (thresholds from :class:`~detservo.servo.robot.SequencingConfig`):

- ``Search``: navigation drives to the search pose (there the gripper scans, see
  :mod:`detservo.servo.api`). -> ``MoveBaseAndGripper`` once the
  target was seen in more than ``search_min_seen - 1`` frames in a row and the robot is
  within ``search_pose_tolerance_m`` / ``_rad`` of the search pose (or navigation has
  arrived); -> ``Failed`` if navigation fails, the search times out, or Search was
  entered more than ``max_searches`` times.
- ``MoveBaseAndGripper``: base servoed to its target, gripper pre-positioned.
  -> ``FineTuneGripper`` when the base is inside tolerance on every axis;
  -> ``Search`` after more than ``move_max_missed`` misses in a row; -> ``Failed`` on timeout.
- ``FineTuneGripper``: gripper servoed in x, y, z; base still. -> ``OpenLoopGrasp`` when
  aligned and in reach; -> ``MoveBaseAndGripper`` when the target is out of the gripper's
  reach and the base is not at its target (moving it can help); -> ``Search`` after more
  than ``fine_tune_max_missed`` misses; -> ``Failed`` on timeout. Out of reach with the
  base at its target (the clearance floor holds it back, see
  :func:`~detservo.servo.targets.clear_of_machine`), moving the base cannot help: the
  gripper stays at the edge of its travel while the standing median settles, and the
  timeout's reason says the target stayed out of reach.
- ``OpenLoopGrasp``: steps ``down``, ``close`` (pick) or ``open`` (put), ``up``, ``home``,
  ``back_off``, each finished when its motion is done; -> ``Done`` after the last;
  -> ``Failed`` when a step times out.
- ``Done`` and ``Failed`` are final.

The sequencer only decides; it sees the world through :class:`Observation` (built by
:class:`detservo.servo.api.VisualServo`), so it can be tested on its own. Every
transition is logged with its time and reason.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import StrEnum

from detservo.servo.robot import SequencingConfig


class State(StrEnum):
    SEARCH = "Search"
    MOVE = "MoveBaseAndGripper"
    FINE_TUNE = "FineTuneGripper"
    GRASP = "OpenLoopGrasp"
    DONE = "Done"
    FAILED = "Failed"

    def __str__(self) -> str:
        return self.value


FINAL = (State.DONE, State.FAILED)


def grasp_steps(action: str) -> tuple[str, ...]:
    return ("down", "close" if action == "pick" else "open", "up", "home", "back_off")


@dataclass(frozen=True)
class Transition:
    t: float
    from_state: str
    to_state: str
    reason: str

    def to_json(self) -> dict:
        d = asdict(self)
        return {"t": d["t"], "from": d["from_state"], "to": d["to_state"], "reason": d["reason"]}


@dataclass(frozen=True)
class Observation:
    """What the sequencer needs to know about one cycle."""

    t: float
    seen_in_row: int = 0
    missed_in_row: int = 0
    near_search_pose: bool = False
    nav_arrived: bool = False
    nav_failed: bool = False
    base_at_target: bool = False
    gripper_aligned: bool = False
    gripper_in_reach: bool = True
    step_done: bool = False  # the current OpenLoopGrasp step's motion has finished


class TaskSequencer:
    """The state machine. ``update(obs)`` applies at most one transition per cycle."""

    def __init__(self, cfg: SequencingConfig, action: str, t: float = 0.0):
        self.cfg = cfg
        self.action = action
        self.steps = grasp_steps(action)
        self.state = State.SEARCH
        self.step_index = 0
        self.t_entered = t
        self.t_step = t
        self.searches = 1
        self.log: list[Transition] = [Transition(t, "start", State.SEARCH.value, "task started")]

    @property
    def step(self) -> str | None:
        return self.steps[self.step_index] if self.state == State.GRASP else None

    @property
    def finished(self) -> bool:
        return self.state in FINAL

    @property
    def reason(self) -> str:
        return self.log[-1].reason

    def go(self, to: State, t: float, reason: str) -> None:
        if self.state in FINAL:
            return
        if to == State.SEARCH:
            self.searches += 1
            if self.searches > self.cfg.max_searches + 1:
                to, reason = (
                    State.FAILED,
                    f"{reason}; Search entered more than {self.cfg.max_searches} times",
                )
        self.log.append(Transition(t, self.state.value, to.value, reason))
        self.state = to
        self.t_entered = t
        if to == State.GRASP:
            self.step_index = 0
            self.t_step = t

    def update(self, o: Observation) -> State:
        c = self.cfg
        s = self.state
        dt = o.t - self.t_entered
        if s == State.SEARCH:
            if o.nav_failed:
                self.go(State.FAILED, o.t, "navigation to the search pose failed")
            elif o.seen_in_row >= c.search_min_seen and (o.near_search_pose or o.nav_arrived):
                self.go(
                    State.MOVE,
                    o.t,
                    f"target seen in {o.seen_in_row} frames in a row near the search pose",
                )
            elif dt > c.search_timeout_s:
                self.go(
                    State.FAILED, o.t, f"target not found within {c.search_timeout_s:g} s of search"
                )
        elif s == State.MOVE:
            if o.missed_in_row > c.move_max_missed:
                self.go(State.SEARCH, o.t, f"target lost ({o.missed_in_row} misses in a row)")
            elif o.base_at_target:
                self.go(State.FINE_TUNE, o.t, "base inside tolerance of its target")
            elif dt > c.move_timeout_s:
                self.go(
                    State.FAILED,
                    o.t,
                    f"base did not reach its target within {c.move_timeout_s:g} s",
                )
        elif s == State.FINE_TUNE:
            if o.missed_in_row > c.fine_tune_max_missed:
                self.go(State.SEARCH, o.t, f"target lost ({o.missed_in_row} misses in a row)")
            elif not o.gripper_in_reach and not o.base_at_target:
                self.go(State.MOVE, o.t, "target out of the gripper's reach")
            elif o.gripper_aligned and o.gripper_in_reach:
                self.go(State.GRASP, o.t, "gripper aligned with its target")
            elif dt > c.fine_tune_timeout_s:
                T = c.fine_tune_timeout_s
                why = (
                    f"gripper not aligned within {T:g} s"
                    if o.gripper_in_reach
                    else f"target still out of the gripper's reach after {T:g} s, "
                    "the base at its target"
                )
                self.go(State.FAILED, o.t, why)
        elif s == State.GRASP:
            if o.step_done:
                self.step_index += 1
                self.t_step = o.t
                if self.step_index >= len(self.steps):
                    self.step_index = len(self.steps) - 1
                    self.go(State.DONE, o.t, f"{self.action} finished")
            elif o.t - self.t_step > c.grasp_step_timeout_s:
                self.go(
                    State.FAILED,
                    o.t,
                    f"grasp step '{self.step}' timed out after {c.grasp_step_timeout_s:g} s",
                )
        return self.state
