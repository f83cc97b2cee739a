"""Progress bars are tqdm's, on standard error; disabled they print nothing."""
from __future__ import annotations

import pytest

from mjmanip.util.progress import advance, progress_bar


def test_progress_bar_moves_to_absolute_values_on_stderr(capsys):
    bar = progress_bar(20.0, "servo", unit="sim s")
    advance(bar, 5.0, note="waypoint 2 reached")
    advance(bar, 12.5)
    advance(bar, 12.0)  # never backwards
    assert bar.n == pytest.approx(12.5)
    bar.close()
    out, err = capsys.readouterr()
    assert out == "" and "servo" in err and "waypoint 2 reached" in err and "sim s" in err


def test_disabled_progress_prints_nothing(capsys):
    bar = progress_bar(3, "design", unit="gen", enabled=False)
    for g in range(3):
        advance(bar, g + 1)
    bar.close()
    assert capsys.readouterr() == ("", "")


def test_bad_total():
    with pytest.raises(ValueError, match="total must be > 0"):
        progress_bar(0, "x")
