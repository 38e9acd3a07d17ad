"""`fork_call`: a function run in a forked child from this process's memory as it is."""

from __future__ import annotations

import os

import pytest

from learners.episodes.child import fork_call
from learners.episodes.errors import UserError

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX fork")


def test_the_child_starts_from_the_parents_state_and_its_changes_stay_in_it():
    state = {"settled": [1, 2, 3]}

    def scoop():
        state["settled"].append(4)  # the child's copy
        return sum(state["settled"]), os.getpid()

    total, child_pid = fork_call(scoop)
    assert total == 10 and child_pid != os.getpid()
    assert state == {"settled": [1, 2, 3]}


def test_the_childs_exception_is_raised_in_the_parent():
    def refuse():
        raise UserError("bad input: the fix")

    with pytest.raises(UserError, match="bad input: the fix"):
        fork_call(refuse)


def test_an_exception_that_does_not_pickle_comes_back_as_its_text():
    class Local(Exception):  # a local class: pickle cannot find it by name
        pass

    def refuse():
        raise Local("named in the traceback")

    with pytest.raises(RuntimeError, match="named in the traceback"):
        fork_call(refuse)
