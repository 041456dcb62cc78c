"""dm_env's own conformance suite (``dm_env.test_utils.EnvironmentTestMixin``) on the task's
dm-control environment, for both action specs: a fresh or ended environment's ``step()`` starts
a new episode, specs are honoured, rewards and observations match their specs."""

from absl.testing import absltest
from dm_env import test_utils

from memetic_mj.rig import dmc


class DiscreteActions(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return dmc.load(seed=0, discrete=True)


class ContinuousSteer(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return dmc.load(seed=0, discrete=False)
