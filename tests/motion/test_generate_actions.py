"""The action table of motion/generate.py: one function and one row per action."""
import pytest

from rgbddog.motion import generate as G


def test_actions_are_the_table_in_order():
    # scripts seed clips by position in ACTIONS (train_prior: seed = 10 * j + k), so the order is kept
    assert G.ACTIONS == ("walk", "trot", "jump", "poles", "table", "sit", "lie_down", "look_around", "turn",
                         "shake", "tail_wag",
                         # issue 15's poses, appended so the ones before keep their positions
                         "lie_side", "curl_up", "roll_over", "play_bow", "stretch_forward", "stretch_back", "rear_up",
                         "sit_stand", "scratch", "turn_sharp", "gallop")
    assert G.ACTIONS == tuple(G._TABLE)


def test_every_row_is_complete():
    for name, row in G._TABLE.items():
        assert callable(row.make) and row.gait in G._GAITS, name
        assert G.ActionSpec(name).validate().action == name


def test_row_facts_set_the_speed(dogs):
    dog = dogs["beagle"]

    def plan(action, **kw):
        return G._Plan(dog, G.ActionSpec(action, **kw), G._TABLE[action])

    assert plan("sit", speed=2.0).speed == 0.0                        # standing actions ignore --speed
    assert plan("poles").speed == pytest.approx(0.8 * plan("walk").speed)
    assert plan("trot").speed > plan("walk").speed                     # the gait's Froude number
    assert plan("walk", speed=1.25).speed == 1.25


def test_a_new_action_is_one_function_and_one_row(dogs, monkeypatch):
    def _crouch(plan):
        body = G._targets(plan, G._body_path(plan))
        body.tgt[:, G.J["root"], 1] -= 0.2 * plan.leg
        return body, ()

    monkeypatch.setitem(G._TABLE, "crouch", G._Action(_crouch))
    monkeypatch.setattr(G, "ACTIONS", tuple(G._TABLE))               # done by the module at import
    motion, props = G.generate(dogs["beagle"], G.ActionSpec("crouch", seconds=0.5))
    assert motion.num_frames == 30 and props == ()
