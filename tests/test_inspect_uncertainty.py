"""``bundle inspect`` shows a value with its standard uncertainty (issue 13, item 5)."""

from __future__ import annotations

from rptcal.bundle import _group_summary
from rptcal.commands.bundle import _format_param
from rptcal.io.hdf5tree import Node


def test_uncertainty_goes_with_its_value():
    node = Node(attrs={"J": 0.511834, "J_u": 0.001234, "J_std": 0.0031, "alpha": 0.025713,
                       "alpha_std": 3.4e-5, "n_tests": 3})
    p = _group_summary(node)["parameters"]
    # J_u (the standard uncertainty) wins over J_std (the test-to-test spread), which stays
    assert p["J"] == {"value": 0.511834, "std": 0.001234}
    assert p["J_std"] == 0.0031 and "J_u" not in p
    assert p["alpha"] == {"value": 0.025713, "std": 3.4e-5} and "alpha_std" not in p
    assert _format_param(p["J"]) == "0.5118 ± 0.0012"
    assert _format_param(p["alpha"]) == "0.025713 ± 0.000034"
    assert _format_param({"value": 151.37, "std": 12.4}) == "151 ± 12"
