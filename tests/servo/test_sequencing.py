"""The task state machine on hand-made observation sequences."""

from __future__ import annotations

import dataclasses

from detservo.servo.robot import load_robot
from detservo.servo.sequencing import Observation, State, TaskSequencer

CFG = load_robot().sequencing


def run(seq, *obs):
    for o in obs:
        seq.update(o)
    return seq.state


def test_search_needs_more_than_two_frames_in_a_row_and_the_search_pose():
    s = TaskSequencer(CFG, "pick")
    assert run(s, Observation(1.0, seen_in_row=5, near_search_pose=False)) == State.SEARCH
    assert run(s, Observation(1.1, seen_in_row=2, near_search_pose=True)) == State.SEARCH
    assert run(s, Observation(1.2, seen_in_row=3, near_search_pose=True)) == State.MOVE
    assert "3 frames in a row" in s.log[-1].reason


def test_full_happy_path_and_grasp_steps_in_order():
    s = TaskSequencer(CFG, "put")
    run(s, Observation(1.0, seen_in_row=3, nav_arrived=True))
    run(s, Observation(2.0, base_at_target=True))
    assert s.state == State.FINE_TUNE
    run(s, Observation(3.0, gripper_aligned=True))
    assert s.state == State.GRASP and s.step == "down"
    seen = []
    t = 3.0
    while s.state == State.GRASP:
        seen.append(s.step)
        t += 0.5
        s.update(Observation(t, step_done=True))
    assert seen == ["down", "open", "up", "home", "back_off"]
    assert s.state == State.DONE and s.finished
    assert [tr.to_state for tr in s.log] == [
        "Search",
        "MoveBaseAndGripper",
        "FineTuneGripper",
        "OpenLoopGrasp",
        "Done",
    ]
    assert all(tr.reason for tr in s.log)
    assert s.log[-1].to_json() == {
        "t": t,
        "from": "OpenLoopGrasp",
        "to": "Done",
        "reason": "put finished",
    }


def test_lost_target_thresholds_differ_per_state():
    s = TaskSequencer(CFG, "pick")
    run(s, Observation(1.0, seen_in_row=3, near_search_pose=True))
    assert run(s, Observation(1.1, missed_in_row=3)) == State.MOVE  # 3 is not "more than 3"
    assert run(s, Observation(1.2, missed_in_row=4)) == State.SEARCH
    assert "4 misses" in s.log[-1].reason
    run(
        s,
        Observation(2.0, seen_in_row=3, near_search_pose=True),
        Observation(2.1, base_at_target=True),
    )
    assert s.state == State.FINE_TUNE
    assert run(s, Observation(2.2, missed_in_row=2)) == State.FINE_TUNE
    assert run(s, Observation(2.3, missed_in_row=3)) == State.SEARCH


def test_out_of_reach_goes_back_to_move():
    s = TaskSequencer(CFG, "pick")
    run(
        s,
        Observation(1.0, seen_in_row=3, near_search_pose=True),
        Observation(1.5, base_at_target=True),
    )
    assert run(s, Observation(2.0, gripper_in_reach=False, gripper_aligned=True)) == State.MOVE
    assert s.log[-1].reason == "target out of the gripper's reach"


def test_out_of_reach_with_the_base_at_its_target_waits_and_does_not_grasp():
    # the clearance floor holds the base back: moving it cannot help, so no hand-back to
    # Move (which would hand straight back, every cycle), and no grasp at the clamped target
    s = TaskSequencer(CFG, "pick")
    run(
        s,
        Observation(1.0, seen_in_row=3, near_search_pose=True),
        Observation(1.5, base_at_target=True),
    )
    stuck = dict(gripper_in_reach=False, gripper_aligned=True, base_at_target=True)
    assert run(s, Observation(2.0, **stuck), Observation(3.0, **stuck)) == State.FINE_TUNE
    assert run(s, Observation(3.1, gripper_aligned=True, base_at_target=True)) == State.GRASP
    s = TaskSequencer(CFG, "pick")
    run(
        s,
        Observation(1.0, seen_in_row=3, near_search_pose=True),
        Observation(1.5, base_at_target=True),
    )
    assert run(s, Observation(1.5 + CFG.fine_tune_timeout_s + 0.1, **stuck)) == State.FAILED
    assert s.reason == (
        f"target still out of the gripper's reach after {CFG.fine_tune_timeout_s:g} s, "
        "the base at its target"
    )


def test_failures_with_reasons():
    s = TaskSequencer(CFG, "pick")
    assert run(s, Observation(0.5, nav_failed=True)) == State.FAILED
    assert "navigation" in s.reason
    assert run(s, Observation(0.6, seen_in_row=9, near_search_pose=True)) == State.FAILED  # final
    s = TaskSequencer(CFG, "pick", t=10.0)
    assert run(s, Observation(10.0 + CFG.search_timeout_s + 0.1)) == State.FAILED
    s = TaskSequencer(CFG, "pick")
    run(s, Observation(1.0, seen_in_row=3, near_search_pose=True))
    assert run(s, Observation(1.0 + CFG.move_timeout_s + 0.1)) == State.FAILED
    s = TaskSequencer(CFG, "pick")
    run(
        s,
        Observation(1.0, seen_in_row=3, near_search_pose=True),
        Observation(1.1, base_at_target=True),
        Observation(1.2, gripper_aligned=True),
    )
    assert run(s, Observation(1.2 + CFG.grasp_step_timeout_s + 0.1)) == State.FAILED
    assert "'down' timed out" in s.reason


def test_search_loop_is_bounded_and_configurable():
    cfg = dataclasses.replace(CFG, max_searches=1)
    s = TaskSequencer(cfg, "pick")
    run(
        s, Observation(1.0, seen_in_row=3, near_search_pose=True), Observation(1.1, missed_in_row=9)
    )
    assert s.state == State.SEARCH
    run(
        s, Observation(2.0, seen_in_row=3, near_search_pose=True), Observation(2.1, missed_in_row=9)
    )
    assert s.state == State.FAILED and "more than 1 times" in s.reason
