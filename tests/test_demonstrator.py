import numpy as np
import pytest

from handfold.world import ScriptedDemonstrator, is_success, smooth


def test_demonstrator_folds_a_smooth_cloth_twice(world_factory):
    world = world_factory(1)
    world.set_state(smooth(world, 1))
    demo = ScriptedDemonstrator(world, seed=1)
    phases = []
    history = [world.measure()]
    while (action := demo.step()) is not None:
        phases.append(action.phase)
        history.append(world.measure())
    assert phases == ["fold1", "fold2"]
    best = max(history, key=lambda m: m.iou)
    assert is_success(best.iou, best.coverage)
    assert history[1].coverage == pytest.approx(0.5, abs=0.12)


def test_demonstrator_keeps_its_actions_on_the_table(world_factory):
    world = world_factory(2)
    # a flat cloth pushed against a table corner: ideal fold targets would lie off the table
    world.set_state(world.sim.flat_state((0.075, 0.075), 0.2))
    demo = ScriptedDemonstrator(world, seed=2, max_actions=3)
    half = world.config.table.half
    while (action := demo.step()) is not None:
        assert np.abs(action.place).max() <= half and np.abs(action.pick).max() <= half
    assert demo.actions_taken >= 2
