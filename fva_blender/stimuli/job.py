"""A stimulus job is data: a frozen, JSON-serialisable description of one video to render.

Executors ship a job to wherever it runs (a spawned process, a Dask worker) as JSON;
:func:`fva_blender.stimuli.run.run_job` turns it into files and a manifest entry. Inputs are
named by absolute path *and* sha256, so a job means the same thing on every machine that mounts
the same files, and ``job_key`` (the hash of everything but the output folder) says whether a
finished output still belongs to the job a set file asks for now.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, fields

from fva_blender import __version__
from fva_blender.behavior.agents import AgentSpec
from fva_blender.synth.pointlight import DEFAULT_LIFETIME_FRAMES

JOB_FORMAT = "fva-stimulus-job/1"


@dataclass(frozen=True)
class AgentJob:
    """One agent, resolved: what it does and where (``spec``, the group driver's ``AgentSpec``),
    and what the manifest says about it.

    side : left | center | right as seen on screen. f_pred : (lo, hi), or None (skeleton studies).
    cues : the model's decision in the manifest's short form; decision / provenance : ``fva model
    pick``'s full answer and where its gait's f came from. override : explicit cues kept against
    the model.
    """

    rating_id: str
    spec: AgentSpec
    side: str = "center"
    description: str = ""
    f_pred: tuple[float, float] | None = None
    cues: dict = field(default_factory=dict)
    decision: dict | None = None
    provenance: dict | None = None
    override: bool = False


@dataclass(frozen=True)
class RenderSpec:
    """How the job is filmed (the manifest's frames/fps/resolution come from here and the result)."""

    style: str = "character"
    engine: str = "workbench"
    quality: str = "preview"
    resolution: tuple[int, int] = (640, 480)
    fps: float = 30.0
    camera: str = "front"
    framing: str = "full"
    duration_s: float | None = None
    max_frames: int | None = None
    follow: bool = True
    eye_m: tuple[float, float, float] | None = None     # camera "viewer": a fixed camera position
    control: str = "none"                                 # point-light control (synth.pointlight)
    dots: int = 15
    lifetime_frames: int = DEFAULT_LIFETIME_FRAMES


@dataclass(frozen=True)
class Job:
    """One stimulus video. ``out_dir`` is where its files go (the set's shared output folder)."""

    id: str
    group: str
    kind: str                      # "scene" (a validation-style stimulus) | "gait" (skeleton study)
    description: str
    seed: int
    agents: tuple[AgentJob, ...]
    render: RenderSpec
    inputs: dict = field(default_factory=dict)      # name -> {"path": abs, "sha256": hex}
    out_dir: str = ""

    def to_dict(self) -> dict:
        return {"format": JOB_FORMAT, **asdict(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def key(self) -> str:
        """sha256 of the job without its output folder (and the project version that renders it)."""
        d = self.to_dict()
        d.pop("out_dir")
        d["fva_blender"] = __version__
        return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    def with_out_dir(self, out_dir: str) -> "Job":
        return Job(**{f.name: getattr(self, f.name) for f in fields(self) if f.name != "out_dir"}, out_dir=out_dir)


def _tuple(v):
    return tuple(_tuple(x) for x in v) if isinstance(v, list) else v


def _make(cls, d: dict):
    names = {f.name for f in fields(cls)}
    return cls(**{k: (_tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names})


def job_from_dict(d: dict) -> Job:
    """Inverse of ``Job.to_dict`` (lists become tuples again, so the round trip is equal)."""
    if d.get("format") != JOB_FORMAT:
        raise ValueError(f"not a stimulus job (format {d.get('format')!r}, expected {JOB_FORMAT!r})")
    agents = tuple(_make(AgentJob, dict(a, spec=_make(AgentSpec, a["spec"]))) for a in d["agents"])
    render = _make(RenderSpec, d["render"])
    rest = {k: v for k, v in d.items() if k not in ("format", "agents", "render")}
    return Job(**rest, agents=agents, render=render)


def job_from_json(text: str) -> Job:
    return job_from_dict(json.loads(text))


def derive_seed(set_seed: int, stimulus_id: str) -> int:
    """A stimulus's seed from the set's seed and its id (stable across runs, machines and order)."""
    h = hashlib.sha256(f"{int(set_seed)}:{stimulus_id}".encode()).digest()
    return int.from_bytes(h[:4], "big") & 0x7FFFFFFF
