"""alpromp._isolation: one call in a child process, with a time limit."""

from __future__ import annotations

import os
import time

import pytest

from alpromp._isolation import IsolatedCallError, call_isolated
from alpromp.formats import DemoFormatError, parse_context


def test_the_result_and_the_exception_come_back():
    assert call_isolated(divmod, 17, 5, timeout=30) == (3, 2)
    assert call_isolated(parse_context, "0.5, 0, 1", source="typed", timeout=30).tolist() == [0.5, 0.0, 1.0]
    with pytest.raises(DemoFormatError, match="typed: cannot parse context"):
        call_isolated(parse_context, "0.5,oops", source="typed", timeout=30)


def test_a_child_past_its_time_or_dead_is_an_error_and_is_gone():
    start = time.monotonic()
    with pytest.raises(IsolatedCallError, match="no answer within 1 s"):
        call_isolated(time.sleep, 60, timeout=1)
    assert time.monotonic() - start < 20  # killed, not waited for
    with pytest.raises(IsolatedCallError, match="died without an answer"):
        call_isolated(os._exit, 3, timeout=30)
