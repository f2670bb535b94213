"""Every test that reads the published data says so with the ``realdata`` marker.

Without the marker a real-data test skips silently when the data is absent (and cannot be
selected with ``-m realdata``); the session summary line counts only marked tests.
"""

from __future__ import annotations

from conftest import REAL_FIXTURES


def test_every_real_data_test_carries_the_marker(request):
    items = request.session.items
    uses_real = [it for it in items if REAL_FIXTURES & set(getattr(it, "fixturenames", ()))]
    unmarked = [it.nodeid for it in uses_real if it.get_closest_marker("realdata") is None]
    assert not unmarked, f"real-data tests without @pytest.mark.realdata: {unmarked}"


def test_the_check_sees_the_real_data_tests(request):
    # vacuous otherwise: in a whole-suite run the fixtures are in use
    if len(request.session.items) > 100:
        assert any(REAL_FIXTURES & set(getattr(it, "fixturenames", ())) for it in request.session.items)
