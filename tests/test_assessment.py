"""The assessment of a fit: the reasons given for strongly correlated pairs."""

from jaxhex._assessment import pair_reason


def test_pair_reasons_name_the_pair():
    assert "series" in pair_reason("C", "c_h")
    assert "series" in pair_reason("C_m@1", "c_h@1")
    assert "breakpoint" in pair_reason("C_m", "A_1")
    assert "ramp" in pair_reason("A_1", "A_2")
    assert "series" not in pair_reason("C_m", "A_1")
    assert "total" in pair_reason("xi", "h_h")
    assert "offset" in pair_reason("offset:s1", "C")
    assert "combination" in pair_reason("m_j", "xi")
