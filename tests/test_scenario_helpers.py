"""Helpers shared by the thesis experiments: the thesis reference values (data file), the
printed-precision row builder, stored claim tests, and the plot helpers."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.report import comparison as cmp
from hmas.report import plots
from hmas.scenarios.reference import thesis_values


def test_thesis_values_keep_the_printed_digits_and_are_copies():
    tilt = thesis_values("tilting")
    assert tilt["table_4_4"]["NMPC"]["2"] == ["3.0", "11.4"]  # "3.0", not 3.0: step 0.1
    assert tilt["table_4_4"]["NMPC"]["6"] == "-" and tilt["table_4_5"]["FL"]["k_m+10"] == "-"
    assert list(tilt["table_4_5"]["NMPC"])[:2] == ["m_b+5", "m_b+10"]  # file order kept
    land = thesis_values("landing")
    assert land["t_track"] == "17.46" and land["lab_thrust"] == "1.10"
    assert thesis_values("formation")["same_effort"]["MA"]["E_s"] == 1212.0
    land["t_track"] = "0"
    assert thesis_values("landing")["t_track"] == "17.46"
    with pytest.raises(InvalidInputError, match="accepted: formation, localization"):
        thesis_values("chapter9")


def test_the_experiments_read_the_data_file():
    from hmas.report.experiments.landing.rows import THESIS
    from hmas.report.experiments.tilting import THESIS_4_4, THESIS_4_5

    assert THESIS_4_4["NMPC"][4] == ("17", "42.5") and THESIS_4_4["FL"][3] is None
    assert THESIS_4_5["FL"]["k_m+5"] == ("2.7", "104") and THESIS == thesis_values("landing")


def test_printed_row_is_a_number_row_at_the_printed_step():
    r = cmp.printed("J", "Fig. 3.4", "23e3", 22.6e3, unit="1/m⁶", key="a.J")
    assert (r.kind, r.thesis, r.unit, r.key) == ("number", 23000.0, "1/m⁶", "a.J")
    assert (r.tolerance.kind, r.tolerance.value, r.tolerance.why) == ("printed", 1000.0,
                                                                        "printed as 23e3")
    assert cmp.printed("c", "s", "1.10", 1.0, "read off").tolerance.value == pytest.approx(0.01)
    with pytest.raises(InvalidInputError, match="not a printed number"):
        cmp.printed("c", "s", "about 2", 1.0)


def test_claim_test_round_trips_through_its_dict():
    t = cmp.paired_test([1.0, 2, 3, 4, 5, 6], [2.0, 3, 5, 6, 8, 9], "less", method="bootstrap",
                        n_boot=200, rng=np.random.default_rng(3))
    back = cmp.ClaimTest.from_dict(t.to_dict())
    assert back == t and isinstance(back.ci, tuple)
    assert cmp.ClaimTest.from_dict(None) is None and cmp.ClaimTest.from_dict({}) is None


def test_plot_helpers(tmp_path):
    plt = plots.pyplot()
    fig, (a, b) = plt.subplots(1, 2)
    a.plot([0, 1], [0, 1], label="x")
    b.plot([0, 1], [1, 0], label="x")
    b.plot([0, 1], [1, 1], label="y")
    leg = plots.legend_once([a, b])
    assert list(leg) == ["x", "y"] and leg["x"] is a.get_lines()[0]
    plots.vlines([a, b], [1.0, None, 2.0], color="k")
    assert len(a.get_lines()) == 3 and len(b.get_lines()) == 4
    plots.ecdf_step(a, np.array([]), np.array([]))
    plots.ecdf_step(a, np.array([1.0, 2.0]), np.array([0.5, 1.0]))
    assert np.array_equal(a.get_lines()[-1].get_xdata(), [0.0, 1.0, 2.0])
    path = plots.save(fig, tmp_path / "f.png", dpi=50, tight=True)
    assert path.read_bytes()[:4] == b"\x89PNG" and not plt.fignum_exists(fig.number)
