"""A stimulus set becomes jobs: the friendliness model decides each agent's cues, pairs are placed
side by side (and mirrored for counterbalancing), inputs are hashed, and jobs are split in shards.

Pure Python (no bpy). The model's decision for every agent is ``fva model pick``'s
(:func:`fva_blender.friendliness.model.decide` on the set's gait library), recorded verbatim with
its provenance; explicit cues in the set file that contradict it are an error unless the agent
says ``override = true``.
"""
from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

from fva_blender.behavior.agents import AgentSpec
from fva_blender.errors import FVAError, SceneError
from fva_blender.io import sniff
from fva_blender.io.digest import sha256_file
from fva_blender.friendliness.library import GaitLibrary, load_library
from fva_blender.friendliness.model import CueDecision, HandGesture, HeadGesture, decide
from fva_blender.retarget.maps import BUILTIN_NAMES
from fva_blender.stimuli.job import AgentJob, Job, RenderSpec, derive_seed
from fva_blender.stimuli.scenes import AgentDecl, SetDecl, StimulusDecl

FLOOR_LOOK_AHEAD_M = 1.5      # an agent without eye contact looks at the floor this far ahead


def cues_of(d: CueDecision) -> dict:
    """The manifest's short form of a decision: f, gait, hand, head, xi."""
    return {"f": d.f_des, "gait": d.gait, "hand": str(d.m_hand), "head": str(d.m_head), "xi": int(d.xi_f)}


def _where(stim_index: int, agent_index: int) -> str:
    return f"stimulus[{stim_index}].agent[{agent_index}]"


def resolve_action(a: AgentDecl, st: StimulusDecl, d: CueDecision, where: str, path: Path) -> tuple[str, dict]:
    """(action, explicit fields) for an agent after the model's decision ``d``; SceneError on a clash."""
    def clash(msg: str) -> None:
        if not a.override:
            raise SceneError(f"key '{where}': {msg} (the model decides this for f = {a.f:g}; set "
                             f"override = true to keep it anyway)", path=path)

    action, extra = a.action, {}
    if action == "answer":
        if st.answer is None:
            raise SceneError(f"key '{where}.action': 'answer' needs the stimulus's answer = \"yes\" | \"no\"",
                             path=path)
        present = d.m_head == HeadGesture.PRESENT
        action = ("nod" if st.answer == "yes" else "shake") if present else "idle"
    elif action in ("nod", "shake"):
        if d.m_head != HeadGesture.PRESENT:
            clash(f"action '{action}' is a head gesture but m_head = absent")
        if st.answer is not None and (action == "nod") != (st.answer == "yes"):
            clash(f"action '{action}' does not answer '{st.answer}'")
    elif action == "idle" and st.answer is not None and d.m_head == HeadGesture.PRESENT:
        clash("no head gesture while answering, but m_head = present")
    if action == "wave":
        model_level = {HandGesture.CLOSED: "closed", HandGesture.OPEN: "open"}.get(d.m_hand)
        level = a.openness or model_level
        if level is None:
            clash("a wave, but m_hand = absent")
            level = "closed"
        elif a.openness is not None and (a.openness == "closed") != (d.m_hand == HandGesture.CLOSED):
            clash(f"openness '{a.openness}', but m_hand = {d.m_hand}")
        extra["openness"] = level
    if action == "gaze":
        contact = d.xi_f if a.contact is None else a.contact
        if a.contact is not None and a.contact != d.xi_f:
            clash(f"contact = {str(a.contact).lower()}, but xi_f = {int(d.xi_f)}")
        extra["contact"] = bool(contact)
    return action, extra


def _slots(st: StimulusDecl, spacing_m: float) -> list[float]:
    """x of each agent (file order): explicit sides, else evenly spread left to right."""
    n = len(st.agents)
    if n == 1:
        return [0.0]
    if all(a.side is not None for a in st.agents):
        pos = {"left": -spacing_m / 2, "center": 0.0, "right": spacing_m / 2}
        return [pos[a.side] for a in st.agents]
    return [spacing_m * (i - (n - 1) / 2) for i in range(n)]


def _side(x: float, xs: list[float]) -> str:
    if len(xs) == 1 or abs(x) < 1e-9:
        return "center"
    return "left" if x < 0 else "right"     # the camera looks along +Y: screen left is world -X


def floor_point_ahead(x: float, y: float, heading_deg: float, ahead_m: float = FLOOR_LOOK_AHEAD_M):
    """(x, y, 0) on the floor ``ahead_m`` in front of an agent at (x, y) facing ``heading_deg``."""
    h = math.radians(heading_deg)
    fx, fy = math.sin(h), -math.cos(h)          # -Y rotated about +Z by heading
    return (round(x + ahead_m * fx, 6), round(y + ahead_m * fy, 6), 0.0)


def _agent_job(a: AgentDecl, st: StimulusDecl, s: SetDecl, lib: GaitLibrary, x: float, xs: list[float],
               where: str, inputs: dict) -> AgentJob:
    d = decide(a.f, lib)
    action, extra = resolve_action(a, st, d, where, s.path)
    entry = lib.get(d.gait)
    walks_gait = action == "walk" and a.bvh is None
    gait_file = _gait_file(lib, d.gait, where, s.path) if walks_gait else str(lib.resolve(entry))
    provenance = {"library": str(lib.path), "library_sha256": sha256_file(lib.path), "gait": d.gait,
                  "gait_file": gait_file, "gait_f": d.gait_f, "gait_source": d.gait_source,
                  "n_raters": entry.n_raters, "method": entry.provenance.get("method", "")}
    bvh = None
    if action == "walk":
        bvh = a.bvh or gait_file
        inputs[f"motion:{a.rating_id}" if len(st.agents) > 1 else "motion"] = bvh
    rig = a.rig or st.rig or s.rig
    if rig not in BUILTIN_NAMES:
        inputs[f"rig:{a.rating_id}" if len(st.agents) > 1 else "rig"] = rig
    look = a.look_at_m
    if look is not None and not (action == "gaze" and not extra["contact"]):
        raise SceneError(f"key '{where}.look_at_m': only for a gaze agent without eye contact", path=s.path)
    if action == "gaze" and not extra["contact"] and look is None:
        look = floor_point_ahead(x, 0.0, a.heading_deg)
    spec = AgentSpec(rig=rig, action=action, bvh=bvh, openness=extra.get("openness", "open"),
                     contact=extra.get("contact", True), look_at_m=look, position_m=(x, 0.0),
                     heading_deg=a.heading_deg, in_place=a.in_place, repeats=a.repeats, start_s=a.start_s,
                     label=a.rating_id)
    return AgentJob(rating_id=a.rating_id, spec=spec, side=_side(x, xs), description=a.description,
                    f_pred=a.f_pred, cues=cues_of(d), decision=d.to_dict(), provenance=provenance,
                    override=a.override)


def _gait_file(lib: GaitLibrary, gait: str, where: str, path: Path) -> str:
    """The library gait's BVH (its path is written in the library): an existing BVH file, checked
    like a set's own ``bvh`` key, the error naming the agent and the library's key."""
    entry = lib.get(gait)
    key = f"key '{where}.action': the model's gait '{gait}' ({lib.path}: key 'gaits.{gait}.file')"
    return str(sniff.bvh_file(entry.file, key, base=lib.path.parent, error=SceneError, path=path))


def _check_start(st: StimulusDecl, i: int, duration_s: float | None, path: Path) -> None:
    """--duration shorter than an agent's ``start_s``: the gesture would never be seen."""
    if duration_s is None:
        return
    for j, a in enumerate(st.agents):
        if a.start_s >= duration_s:
            raise SceneError(f"key '{_where(i, j)}.start_s': {a.start_s:g} s is not within --duration "
                             f"{duration_s:g} s", path=path)


def _library(s: SetDecl) -> GaitLibrary:
    try:
        return load_library(s.library)
    except FVAError as exc:
        raise SceneError(f"key 'set.library': {exc}", path=s.path) from None


def _render_spec(s: SetDecl, st: StimulusDecl, quality: str | None, max_frames: int | None,
                 duration_s: float | None) -> RenderSpec:
    q = quality or s.quality
    engine = "cycles" if q == "final" and s.engine == "workbench" else s.engine
    return RenderSpec(style=s.style, engine=engine, quality=q, resolution=s.resolution, fps=s.fps,
                      camera=st.camera, framing=st.framing, duration_s=duration_s or st.duration_s,
                      max_frames=max_frames)


def hashed_inputs(paths: dict[str, str]) -> dict:
    return {k: {"path": str(Path(p).resolve()), "sha256": sha256_file(p)} for k, p in sorted(paths.items())}


def expand_set(s: SetDecl, out_dir: str | Path, *, quality: str | None = None, max_frames: int | None = None,
               duration_s: float | None = None) -> list[Job]:
    """Every job of set ``s`` (counterbalanced pairs give two), sorted by id."""
    lib = _library(s)
    jobs = []
    for i, st in enumerate(s.stimuli):
        _check_start(st, i, duration_s, s.path)
        xs = _slots(st, s.spacing_m)
        orders = [("", xs)]
        if st.counterbalance:
            orders = [("_lr", sorted(xs)), ("_rl", sorted(xs, reverse=True))]
        for suffix, order in orders:
            sid = st.id + suffix
            paths: dict[str, str] = {}
            agents = tuple(_agent_job(a, st, s, lib, x, order, _where(i, j), paths)
                           for j, (a, x) in enumerate(zip(st.agents, order)))
            agents = tuple(sorted(agents, key=lambda ag: ag.spec.position_m[0]))     # left to right on screen
            paths["library"] = str(lib.path)
            jobs.append(Job(id=sid, group=st.group, kind="scene", description=st.description,
                            seed=st.seed if st.seed is not None else derive_seed(s.seed, sid), agents=agents,
                            render=_render_spec(s, st, quality, max_frames, duration_s),
                            inputs=hashed_inputs(paths), out_dir=str(Path(out_dir).resolve())))
    return sorted(jobs, key=lambda j: j.id)


_SHARD = re.compile(r"^\s*(\d+)\s*/\s*(\d+)\s*$")


def parse_shard(text: str) -> tuple[int, int]:
    """``"2/4"`` -> (2, 4): shard 2 of 4, 1-based; SceneError for anything else."""
    m = _SHARD.match(text or "")
    if not m or not (1 <= int(m.group(1)) <= int(m.group(2))):
        raise SceneError(f"--shard must look like i/N with 1 <= i <= N (e.g. 2/4), got '{text}'")
    return int(m.group(1)), int(m.group(2))


def shard(jobs: list[Job], i: int, n: int) -> list[Job]:
    """The jobs of shard ``i`` of ``n`` (1-based): every n-th job of the id-sorted list.

    Round robin over ids mixes long and short stimuli evenly across shards; the shards are
    disjoint and together hold every job, whatever N.
    """
    ordered = sorted(jobs, key=lambda j: j.id)
    return ordered[i - 1::n]


def with_overrides(jobs: list[Job], **render_fields) -> list[Job]:
    """The same jobs with some ``RenderSpec`` fields replaced (e.g. ``max_frames`` for tests)."""
    return [replace(j, render=replace(j.render, **render_fields)) for j in jobs]
