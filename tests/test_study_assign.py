"""Balanced assignment (`fva study assign`): K per participant, >= M per video, prefix balance, seeds."""
from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st

from fva_blender.cli import main
from fva_blender.errors import StudyError
from fva_blender.study.assign import assign, fnv1a32, min_participants, read_assignment, slot_for
from fva_blender.io.manifest import Agent, Stimulus, StimulusSet
from study_helpers import tiny_set


def _set(n_groups: int, pair_groups: int = 0) -> StimulusSet:
    """An in-memory set: singles g0.., and pairs in both L/R orders (two stimuli per group)."""
    stims = [Stimulus(id=f"g{i}", group=f"g{i}", file="x.mp4", agents=(Agent(f"g{i}", "center", (0.5, 0.5)),))
             for i in range(n_groups - pair_groups)]
    for i in range(pair_groups):
        a, b = Agent(f"p{i}.a", "left", (0.5, 1.0)), Agent(f"p{i}.b", "right", (0.0, 0.5))
        stims.append(Stimulus(id=f"p{i}_lr", group=f"p{i}", file="x.mp4", agents=(a, b)))
        stims.append(Stimulus(id=f"p{i}_rl", group=f"p{i}", file="x.mp4",
                              agents=(Agent(b.rating_id, "left", b.f_pred), Agent(a.rating_id, "right", a.f_pred))))
    return StimulusSet(path=None, folder=None, name="mem", stimuli=tuple(stims))


def test_paper_design_49_gaits_10_each_at_least_10():
    s = _set(49)
    a = assign(s, per_participant=10, min_responses=10, seed=1)
    assert a.named == min_participants(49, 10, 10) == 49
    counts = a.counts()
    assert len(counts) == 49 and min(counts.values()) >= 10 and max(counts.values()) - min(counts.values()) <= 1
    for slot in a.slots:
        groups = [t.group for t in slot.trials]
        assert len(groups) == 10 == len(set(groups))


@settings(max_examples=40, derandomize=True, deadline=None)
@given(n=st.integers(1, 15), pairs=st.integers(0, 3), k=st.integers(1, 15), m=st.integers(1, 6),
       extra=st.integers(0, 5), seed=st.integers(0, 2 ** 16))
def test_every_prefix_is_balanced(n, pairs, k, m, extra, seed):
    pairs = min(pairs, n)
    k = min(k, n)
    s = _set(n, pairs)
    need = min_participants(n, k, m)
    a = assign(s, per_participant=k, min_responses=m, seed=seed, participants=need + extra)
    assert min(a.counts().values()) >= m
    seen: dict[str, int] = {}
    for slot in a.slots:                          # named and spare slots alike
        assert len({t.group for t in slot.trials}) == k
        for t in slot.trials:
            seen[t.group] = seen.get(t.group, 0) + 1
        full = [seen.get(g, 0) for g in s.groups()]
        assert max(full) - min(full) <= 1
    # the L/R renderings of a pair and the agent rated first are balanced within one
    by_stim: dict[str, int] = {}
    first: dict[str, list[int]] = {}
    for slot in a.slots:
        for t in slot.trials:
            by_stim[t.stimulus] = by_stim.get(t.stimulus, 0) + 1
            if t.first_side != "center":
                first.setdefault(t.stimulus, [0, 0])[t.first_side == "right"] += 1
    for i in range(pairs):
        assert abs(by_stim.get(f"p{i}_lr", 0) - by_stim.get(f"p{i}_rl", 0)) <= 1
    for lr in first.values():
        assert abs(lr[0] - lr[1]) <= 1


def test_seeded_and_order_randomised():
    s = _set(12)
    a1, a2 = assign(s, per_participant=6, seed=5), assign(s, per_participant=6, seed=5)
    b = assign(s, per_participant=6, seed=6)
    assert a1 == a2 and a1 != b
    orders = {tuple(t.group for t in slot.trials) for slot in a1.slots}
    assert len(orders) == len(a1.slots)          # not one fixed order


def test_round_trip_and_slot_for():
    a = assign(_set(6, 1), per_participant=3, min_responses=2, seed=0, pids=["ann", "bob", "cy", "dee", "eve"])
    back = read_assignment(json.loads(json.dumps(a.to_dict())), "a.json")
    assert back == a
    assert slot_for(a, "bob") == a.slots[1]
    spare = slot_for(a, "someone")
    assert spare in a.slots[a.named:] and slot_for(a, "someone") == spare
    assert fnv1a32("") == 0x811C9DC5 and fnv1a32("a") == 0xE40C292C      # FNV-1a test vectors


@pytest.mark.parametrize("kwargs, message", [
    ({"per_participant": 9}, "the set has 6 videos"),
    ({"min_responses": 0}, "expected at least 1"),
    ({"participants": 2, "min_responses": 10}, "at least 20 are needed"),
    ({"pids": ["a", "a"] + [str(i) for i in range(30)]}, "unique"),
    ({"pids": ["a"]}, "1 participant ids, but 20 are needed"),
])
def test_bad_requests(kwargs, message):
    with pytest.raises(StudyError, match=message):
        assign(_set(6), **{"per_participant": 3, **kwargs})


def test_cli_writes_assignment(tmp_path):
    manifest = tiny_set(tmp_path / "set", n_single=4)
    out = tmp_path / "a.json"
    res = CliRunner().invoke(main, ["study", "assign", str(manifest), "--per-participant", "3",
                                    "--min-responses", "4", "--seed", "2", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "7 participants x 3 videos; responses per video 4..5 over 5 videos" in res.output
    doc = json.loads(out.read_text())
    assert doc["format"] == "fva-study-assignment/1" and doc["named"] == 7 and len(doc["slots"]) == 17
    res = CliRunner().invoke(main, ["study", "assign", str(manifest), "--per-participant", "9", "-o", str(out)])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "--per-participant 9" in res.output
