"""Round 4: tests against what the mutation run resumed in the fifth wave's fourth session found
without a test (see test_round_1.py's doc: a file here is added, then never edited).

The engine's compiled start of trials (``KinematicBackend.reset_at_start`` and its kernel) is
specified by tests/test_kinematic_start.py, a file outside ``[tool.mutmut]``'s test selection
(which cannot grow without resetting the run): its mutants read "no tests". The same
specifications run here, inside the selection."""

import pytest

from memetic_mj.config import Fleet

MIXED = Fleet(wheelbase_spread=0.3, hitch_offset_spread=0.3, trailer_length_spread=0.3, seed=1)


@pytest.mark.parametrize("fleet", [None, MIXED], ids=["one build", "mixed fleet"])
def test_the_compiled_start_of_trials_is_the_reset_to_the_start_pose(fleet):
    from test_kinematic_start import test_the_compiled_start_is_the_reset_to_the_start_pose_bit_for_bit as check

    check(fleet)


@pytest.mark.parametrize("fleet", [None, MIXED], ids=["one build", "mixed fleet"])
def test_trials_started_by_the_compiled_start_end_as_reset_ones_do(fleet):
    from test_kinematic_start import test_trials_started_either_way_end_the_same as check

    check(fleet)
