"""The batch: every insect's trajectory is exactly its own run_closed_loop, whatever the batch around it."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flap_ros.core.batch import BatchMember, run_batch
from flap_ros.core.closed_loop import run_closed_loop
from flap_ros.core.controller import load_controller_gains


def _members():
    g = load_controller_gains()
    softer = dataclasses.replace(g, direct=dataclasses.replace(g.direct, K_position=tuple(
        tuple(0.7 * v for v in row) for row in g.direct.K_position))) if g.direct.K_position is not None else g
    return [BatchMember("kick_wx", strokes=6), BatchMember("gust_1cos", seed=5, strokes=7),
            BatchMember("turbulence", seed=11, strokes=6), BatchMember("turbulence", seed=12, strokes=6, gains=softer),
            BatchMember("hover", strokes=5, options={"samples_per_stroke": 20}),
            BatchMember("kick_vz", strokes=8, options={"max_position_deviation_m": 1e-6})]    # diverges at once


@pytest.mark.parametrize("workers", [1, 2])
def test_each_member_flies_its_own_run_closed_loop(workers):
    ms = _members()
    got = run_batch(ms, workers=workers, chunk_size=2)
    assert len(got) == len(ms)
    for m, r in zip(ms, got):
        ref = run_closed_loop(m.scenario, strokes=m.strokes, seed=m.seed, gains=m.gains, **m.options)
        assert np.array_equal(r.t_ns, ref.t_ns) and np.array_equal(r.x, ref.x)
        assert np.array_equal(r.commands, ref.commands)
        assert (r.divergence is None) == (ref.divergence is None)
    assert got[-1].divergence is not None and got[0].divergence is None
    # the two turbulence seeds (and the two gains) are different flights
    assert not np.array_equal(got[2].x, got[3].x)


def test_bad_members_are_rejected():
    with pytest.raises(TypeError, match="BatchMember"):
        run_batch(["kick_wx"])
    with pytest.raises(ValueError, match="workers"):
        run_batch([BatchMember("hover", strokes=1)], workers=0)
    assert run_batch([]) == []


def test_branches_of_a_tree_are_their_own_runs():
    from flap_ros.control.flown_tuning import _shifted
    from flap_ros.core.batch import BatchTree, fly_tree
    from flap_ros.core.scenario import load_scenario

    hover = load_scenario("hover")
    kicks = [_shifted(k, 8, 6) for k in ("kick_wx", "kick_vy")]
    other = dataclasses.replace(kicks[0], sensor=dataclasses.replace(kicks[0].sensor, rate_delay_strokes=0.5))
    tree = BatchTree(BatchMember(hover, strokes=14), ((kicks[0], None), (kicks[1], 12), (other, None)), 3)
    got = fly_tree(tree)
    refs = [run_closed_loop(hover, strokes=14), run_closed_loop(kicks[0]), run_closed_loop(kicks[1], strokes=12),
            run_closed_loop(other)]                         # (the last differs before the fork: flown alone)
    for r, ref in zip(got, refs):
        assert np.array_equal(r.t_ns, ref.t_ns) and np.array_equal(r.x, ref.x)
        assert np.array_equal(r.commands, ref.commands) and np.array_equal(r.commands_unlimited,
                                                                           ref.commands_unlimited)
    assert not np.array_equal(got[1].x[-1], got[0].x[-1])     # the branch was kicked
    # a fork after the kick reached the physics cannot share the trunk: flown alone, still exact
    late = fly_tree(BatchTree(BatchMember(hover, strokes=14), ((kicks[0], None),), 6))
    assert np.array_equal(late[1].x, refs[1].x)
    # through run_batch (processes): the tree's entry is the list of its runs
    out = run_batch([tree, BatchMember(hover, strokes=3)], workers=2)
    assert isinstance(out[0], list) and np.array_equal(out[0][2].x, refs[2].x) and out[1].x.shape[0] == 31


def _t_end(run):
    """A member's reduce (module level: it crosses to the workers): what a caller keeps of a run, and where."""
    import os

    return int(run.t_ns[-1]), run.divergence is not None, os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_members_reduce_is_applied_where_it_is_flown(workers):
    ms = [BatchMember("kick_wx", strokes=4, reduce=_t_end), BatchMember("hover", strokes=3),
          BatchMember("kick_vz", strokes=8, options={"max_position_deviation_m": 1e-6}, reduce=_t_end)]
    import os

    got = run_batch(ms, workers=workers, chunk_size=1)
    assert got[0][:2] == _t_end(run_closed_loop("kick_wx", strokes=4))[:2]
    assert np.array_equal(got[1].x, run_closed_loop("hover", strokes=3).x)
    assert got[2][1] is True
    assert (got[0][2] == os.getpid()) == (workers == 1)          # reduced in the worker that flew it
    from flap_ros.core.batch import BatchTree, fly_tree
    with pytest.raises(ValueError, match="trunk's reduce"):
        fly_tree(BatchTree(BatchMember("hover", strokes=3, reduce=_t_end), (("kick_wx", None),), 1))


def test_gains_mappings_one_after_another_are_each_their_own():
    """A, B, A in one process each fly as alone; a mapping equal by == but of other types (a bool for a number) is
    parsed on its own, so the parser refuses it as it would alone."""
    import copy

    import yaml

    from flap_ros.core.controller import default_gains_path
    from flap_ros.core.laws import gains_from_data

    with open(default_gains_path()) as fh:
        A = yaml.safe_load(fh)
    B = copy.deepcopy(A)
    B["direct"]["K_position"] = (0.8 * np.asarray(B["direct"]["K_position"], float)).tolist()
    got = run_batch([BatchMember("kick_wx", strokes=3, gains=g) for g in (A, B, A)], workers=1)
    for g, r in zip((A, B, A), got):
        assert np.array_equal(r.x, run_closed_loop("kick_wx", strokes=3, gains=gains_from_data(g)).x)
    assert not np.array_equal(got[0].x, got[1].x)
    from flap_ros.core.config import ConfigError

    assert A["direct"]["rate_delay_strokes"] == 1.0
    C = copy.deepcopy(A)
    C["direct"]["rate_delay_strokes"] = True
    assert C == A
    with pytest.raises(ConfigError, match="expected a number, got bool"):
        run_batch([BatchMember("kick_wx", strokes=3, gains=A), BatchMember("kick_wx", strokes=3, gains=C)], workers=1)


def test_chunk_sizes_given_one_by_one_keep_the_members_order():
    """``chunk_size`` as a sequence: tasks of those sizes in turn, the results in the members' order (the tuning
    hands whole candidates first and single runs last); sizes that do not add up to the members are refused."""
    from concurrent.futures import ThreadPoolExecutor

    ms = [BatchMember("hover", strokes=2 + k % 3) for k in range(5)]
    seen = []

    class Recording(ThreadPoolExecutor):
        def map(self, fn, chunks):
            chunks = list(chunks)
            seen.extend(len(c) for c in chunks)
            return super().map(fn, chunks)

    with Recording(2) as ex:
        got = run_batch(ms, executor=ex, chunk_size=[3, 1, 1])
    assert seen == [3, 1, 1]
    assert [g.commands.shape[0] for g in got] == [m.strokes for m in ms]
    for bad in ([3, 1], [3, 0, 2], [6]):
        with pytest.raises(ValueError, match="sum to the 5 members"):
            run_batch(ms, executor=ThreadPoolExecutor(1), chunk_size=bad)
        with pytest.raises(ValueError, match="sum to the 5 members"):           # in process too
            run_batch(ms, workers=1, chunk_size=bad)
    with Recording(2) as ex:                                                   # an integer of numpy's type
        seen.clear()
        run_batch(ms, executor=ex, chunk_size=np.int64(2))
    assert seen == [2, 2, 1]
