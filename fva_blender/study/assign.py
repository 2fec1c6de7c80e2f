"""Balanced assignment of videos to participants (paper Section 4.1.2: 10 videos each, >= 10 responses).

The unit of assignment is a stimulus *group*: the L/R renderings of one pair (``nodding_lr``,
``nodding_rl``) are one video in two mirrorings, rate the same agents, and a participant sees at most
one of them. Each participant ("slot") gets ``K`` distinct groups in a random order.

Balance: slots are built one after another, each taking the ``K`` groups with the fewest viewers so
far (random among equals). After every slot the groups' viewer counts differ by at most one, so
*any prefix* of the slot list is as balanced as possible; ``ceil(G * M / K)`` slots give every group
at least ``M`` viewers. Within a group the variant with fewer viewers is shown, and for a pair the
agent rated first (left or right) alternates, both with random tie-breaks.

Slots beyond the named participants are *spare*: the web bundle gives a participant whose ``?pid=``
is unknown the spare slot picked by a hash of the pid (stable on reload), and a participant without
a pid a random spare slot. A static page cannot count visitors, so only named pids guarantee the
exact balance; spare slots keep it in expectation. Randomness comes from one seeded
``numpy.random.Generator``; the same inputs and seed give the same assignment.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fva_blender.errors import StudyError
from fva_blender.io.checks import INT64_MAX
from fva_blender.io.manifest import StimulusSet

FORMAT = "fva-study-assignment/1"
# Limits no real study reaches (the paper: 49 videos, 10 each, >= 10 responses: 49 participants).
# Slots are built one by one, so these bound the time `assign` can be asked to take (seconds).
MAX_RESPONSES = 1000           # --min-responses
MAX_PARTICIPANTS = 10_000      # listed slots (--participants, --pids, or the minimum M needs)
MAX_SPARE = 10_000             # --spare
MAX_TRIALS = 200_000           # slots x --per-participant (10,000 listed + 10,000 spare x 10 videos: ~2 s)
MAX_SEED = INT64_MAX           # the project's seed range


@dataclass(frozen=True)
class Trial:
    """One video of a slot; ``first_side`` is the agent rated first ("left"/"right"; "center" if single)."""

    stimulus: str
    group: str
    first_side: str


@dataclass(frozen=True)
class Slot:
    pid: str
    trials: tuple[Trial, ...]


@dataclass(frozen=True)
class Assignment:
    per_participant: int
    min_responses: int
    seed: int
    named: int                     # slots[:named] belong to the listed pids, the rest are spare
    slots: tuple[Slot, ...]

    def counts(self, named_only: bool = True) -> dict[str, int]:
        """Viewers per group over the named slots (or all slots)."""
        out: dict[str, int] = {}
        for slot in self.slots[:self.named] if named_only else self.slots:
            for t in slot.trials:
                out[t.group] = out.get(t.group, 0) + 1
        return out

    def to_dict(self) -> dict:
        return {"format": FORMAT, "per_participant": self.per_participant,
                "min_responses": self.min_responses, "seed": self.seed, "named": self.named,
                "slots": [{"pid": s.pid, "trials": [asdict(t) for t in s.trials]} for s in self.slots]}


def min_participants(n_groups: int, per_participant: int, min_responses: int) -> int:
    """Fewest slots giving every one of ``n_groups`` groups at least ``min_responses`` viewers."""
    return math.ceil(n_groups * min_responses / per_participant)


def _pick_lowest(counts: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the ``k`` smallest counts, ties broken at random (counts are integers)."""
    return np.argsort(counts + rng.random(counts.size) * 0.5, kind="stable")[:k]


def build_slots(stimuli: StimulusSet, n_slots: int, per_participant: int,
                rng: np.random.Generator) -> list[tuple[Trial, ...]]:
    """``n_slots`` prefix-balanced trial lists (see the module docstring)."""
    groups = stimuli.groups()
    names = list(groups)
    group_n = np.zeros(len(names))
    variant_n = {g: np.zeros(len(v)) for g, v in groups.items()}
    first_left = {s.id: np.zeros(2) for s in stimuli.stimuli}      # [left first, right first]
    slots = []
    for _ in range(n_slots):
        chosen = _pick_lowest(group_n, per_participant, rng)
        group_n[chosen] += 1
        trials = []
        for gi in chosen:
            g = names[gi]
            vi = _pick_lowest(variant_n[g], 1, rng)[0]
            variant_n[g][vi] += 1
            stim = groups[g][vi]
            side = stim.agents[0].side
            if stim.is_pair:
                si = _pick_lowest(first_left[stim.id], 1, rng)[0]
                first_left[stim.id][si] += 1
                side = (stim.agents[0].side, stim.agents[-1].side)[si]
            trials.append(Trial(stimulus=stim.id, group=g, first_side=side))
        slots.append(tuple(trials[i] for i in rng.permutation(len(trials))))
    return slots


def assign(stimuli: StimulusSet, *, per_participant: int = 10, min_responses: int = 10, seed: int = 0,
           pids: list[str] | None = None, participants: int | None = None,
           spare: int | None = None) -> Assignment:
    """A seeded balanced assignment of ``stimuli``'s groups to participants.

    per_participant : K, videos per participant (at most the number of groups).
    min_responses : M, viewers every group gets at least, over the named slots.
    pids : participant ids for the named slots (default ``p001``...); more than the minimum is fine.
    participants : number of named slots when ``pids`` is not given (default: the minimum).
    spare : extra slots for unknown or missing pids (default: as many as named, at least 10).
    """
    n_groups = len(stimuli.groups())
    _check_options(n_groups, per_participant, min_responses, seed, participants, spare)
    need = min_participants(n_groups, per_participant, min_responses)
    if need > MAX_PARTICIPANTS:
        raise StudyError(f"--min-responses {min_responses}: {n_groups} videos x {min_responses} responses at "
                         f"{per_participant} videos each need {need} participants; at most {MAX_PARTICIPANTS}")
    if pids is not None:
        if len(set(pids)) != len(pids) or any(not p.strip() for p in pids):
            raise StudyError("participant ids must be unique and non-empty")
        if len(pids) > MAX_PARTICIPANTS:
            raise StudyError(f"{len(pids)} participant ids; at most {MAX_PARTICIPANTS}")
        if len(pids) < need:
            raise StudyError(f"{len(pids)} participant ids, but {need} are needed for {n_groups} videos x "
                             f"{min_responses} responses at {per_participant} videos each")
    else:
        n = need if participants is None else participants
        if n < need:
            raise StudyError(f"--participants {n}: at least {need} are needed for {n_groups} videos x "
                             f"{min_responses} responses at {per_participant} videos each")
        pids = [f"p{i + 1:03d}" for i in range(n)]
    n_spare = max(len(pids), 10) if spare is None else spare
    if (len(pids) + n_spare) * per_participant > MAX_TRIALS:
        raise StudyError(f"{len(pids)} participants + {n_spare} spare slots x {per_participant} videos is "
                         f"{(len(pids) + n_spare) * per_participant} trials; at most {MAX_TRIALS}")
    rng = np.random.default_rng(seed)
    trial_lists = build_slots(stimuli, len(pids) + n_spare, per_participant, rng)
    slots = [Slot(pid=pids[i] if i < len(pids) else f"spare-{i - len(pids) + 1:03d}", trials=t)
             for i, t in enumerate(trial_lists)]
    return Assignment(per_participant=per_participant, min_responses=min_responses, seed=seed,
                      named=len(pids), slots=tuple(slots))


def _check_options(n_groups: int, per_participant: int, min_responses: int, seed: int,
                   participants: int | None, spare: int | None) -> None:
    """Each option a whole number in its range (the error names the option and the range)."""
    def whole(v) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if not whole(per_participant) or not 1 <= per_participant <= n_groups:
        raise StudyError(f"--per-participant {per_participant}: the set has {n_groups} videos "
                         f"(stimulus groups), so each participant can see 1..{n_groups}")
    if not whole(min_responses) or min_responses < 1:
        raise StudyError(f"--min-responses {min_responses}: expected at least 1")
    if min_responses > MAX_RESPONSES:
        raise StudyError(f"--min-responses {min_responses}: expected at most {MAX_RESPONSES}")
    for option, v, lo, hi in (("--seed", seed, 0, MAX_SEED), ("--participants", participants, 1, MAX_PARTICIPANTS),
                              ("--spare", spare, 0, MAX_SPARE)):
        if v is not None and (not whole(v) or not lo <= v <= hi):
            raise StudyError(f"{option} {v}: expected a whole number in {lo}..{hi}")


def fnv1a32(text: str) -> int:
    """32-bit FNV-1a of ``text``'s UTF-8 bytes; the bundle's JavaScript computes the same hash."""
    h = 0x811C9DC5
    for b in text.encode("utf-8"):
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def slot_for(assignment: Assignment, pid: str) -> Slot:
    """The slot a known pid owns, or the spare slot its hash picks (what the bundle does)."""
    for slot in assignment.slots[:assignment.named]:
        if slot.pid == pid:
            return slot
    spare = assignment.slots[assignment.named:] or assignment.slots
    return spare[fnv1a32(pid) % len(spare)]


def read_assignment(doc: dict, path: str) -> Assignment:
    """An :class:`Assignment` from its JSON form; ``StudyError`` naming ``path`` if malformed."""
    try:
        if doc.get("format") != FORMAT:
            raise StudyError(f"format: expected {FORMAT!r}", path=path)
        slots = tuple(Slot(pid=str(s["pid"]), trials=tuple(Trial(**t) for t in s["trials"]))
                      for s in doc["slots"])
        return Assignment(per_participant=int(doc["per_participant"]), min_responses=int(doc["min_responses"]),
                          seed=int(doc["seed"]), named=int(doc["named"]), slots=slots)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise StudyError(f"not an assignment written by `fva study assign` ({type(exc).__name__}: {exc})",
                         path=path) from None
