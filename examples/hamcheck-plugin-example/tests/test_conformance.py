"""A plugin author's test: hamcheck's conformance checks against this package's generator."""

from hamcheck_plugin_example.linear import LinearExtrapolation

from hamcheck.testing import check_generator


def test_linear_extrapolation_conforms():
    check_generator(LinearExtrapolation, "2dof", lengths=(1, 2, 50, 1000), n=3)
