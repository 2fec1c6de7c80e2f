"""Automatic rig maps: the canonical roles of a skeleton no map under ``rigs/`` names.

``infer_map(skeleton)`` reads the roles from the skeleton itself, in named passes:

1. **names** become tokens (``CC_Base_L_Upperarm`` -> cc, base, l, upperarm; namespaces dropped);
   a side token (left/l, right/r, any case or separator) gives the side, and helper tokens (twist,
   roll, RIGMESH, share bones, face, fingers) mark joints that never get a role;
2. **topology**: End Sites become leaf nodes; the shortest leaf chains (helpers first) are pruned
   until five limbs remain. The first split below the root is the hips; the three limbs on one
   side of it are the upper body, their split the chest; the other two are the legs; the head is
   the odd one of the upper three;
3. **rest geometry**: up = feet -> head top; forward = ankle -> toe; left = up x forward. The
   names decide left and right when they say; geometry fills in (and is reported) otherwise;
4. **roles along each chain**: thigh and shin are the longest consecutive downward pair; hand,
   forearm, upper arm and clavicle are the last four arm joints; zero-length links and helpers
   are skipped;
5. **units** from the standing height (``stature``).

The result (:class:`Inference`) says which joint got which role and where it had to guess, and
``rig_toml`` writes it as an editable rig file in the format of ``rigs/cmu_mb.toml``. Results are
cached per hierarchy (names, parents, offsets, End Sites).
"""
from __future__ import annotations

import functools
import heapq
import re
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from fva_blender.core import rotations as rot
from fva_blender.core.skeleton import Skeleton
from fva_blender.errors import RigError
from fva_blender.retarget.humanoid import CANONICAL_JOINTS, REQUIRED_JOINTS
from fva_blender.retarget.maps import REST_POSED, SIGNED_AXES, TIP_END, TIP_PARENT, RigMap, normalize_name
from fva_blender.retarget.stature import infer_unit, standing_height, unit_name

INFERRED = "inferred"
FEET_AND_TOES = ("left_foot", "left_toe", "right_foot", "right_toe")
_WORD = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
HELPER_TOKENS = frozenset("twist roll rigmesh share sharebone helper dummy null nub ik pole prop breast ribs rib "
                          "weapon attach socket".split())
FACE_TOKENS = frozenset("jaw jawroot tongue teeth tooth eye eyes eyeball eyelid lid brow eyebrow lip lips cheek "
                        "nose ear mouth chin forehead face facial".split())
FINGER_TOKENS = frozenset("thumb index middle mid ring pinky pinkie little finger fingers carpal metacarpal "
                          "big".split())
TOP_TOKENS = frozenset("top end nub site".split())


@functools.lru_cache(maxsize=8192)
def name_tokens(name: str) -> tuple[str, ...]:
    """Lower-case words of a joint name, namespace dropped: ``'Character1_LeftArm'`` -> character, 1, left, arm."""
    words = []
    for w in _WORD.findall(re.split(r"[:|]", name)[-1]):
        w = w.lower()
        for side in ("left", "right"):          # "LEFTARM", "leftarm": one token, split the side off
            if w.startswith(side) and len(w) > len(side):
                words.extend((side, w[len(side):]))
                break
        else:
            words.append(w)
    return tuple(words)


def side_of(tokens: tuple[str, ...]) -> str | None:
    """"L", "R" or None from side tokens."""
    left = any(t in ("left", "l") for t in tokens)
    right = any(t in ("right", "r") for t in tokens)
    return "L" if left and not right else "R" if right and not left else None


def helper_kind(tokens: tuple[str, ...]) -> str | None:
    """"face", "finger", "helper" (twist, roll, RIGMESH...) or None for a body joint."""
    s = set(tokens)
    if s & FACE_TOKENS:
        return "face"
    if s & FINGER_TOKENS:
        return "finger"
    if s & HELPER_TOKENS:
        return "helper"
    return None


@dataclass(frozen=True)
class Inference:
    """An inferred map and how it was found.

    rig_map : the map (name "inferred"; ``[rig] up``/``forward`` give the file's axes).
    roles : {canonical joint: joint name}.
    guesses : where the inference had to guess (empty when names and geometry agreed).
    helpers : joints recognised as helpers (twist, roll, RIGMESH, face, fingers), left unmapped.
    zero_length : limb-chain joints at the same place as the next one (the next takes the role).
    up, forward : signed file axes ("+y", "+z"...) of the figure's up and facing at rest.
    unit_scale_m : metres per file unit; unit_guessed : True when it came from proportions only.
    height_m : standing height; height_method : how it was measured.
    rest_pose : "" when the zero pose is the rest; else which posed frames gave the rest
        (``retarget.posed``: the skeleton inferred from is the motion re-expressed on that rest).
    """

    rig_map: RigMap
    roles: dict[str, str]
    guesses: tuple[str, ...]
    helpers: tuple[str, ...]
    up: str
    forward: str
    unit_scale_m: float
    height_m: float
    height_method: str
    tips: dict[str, str] = field(default_factory=dict)
    zero_length: tuple[str, ...] = ()
    rest_pose: str = ""


@dataclass
class _Tree:
    """The skeleton with End Sites as extra leaf nodes (index >= J)."""

    parents: list[int]
    pos: np.ndarray
    names: list[str]
    real: int                 # number of real joints
    children: list[list[int]]


def _tree(skeleton: Skeleton) -> _Tree:
    pos, quat = skeleton.rest_world()
    parents = [int(p) for p in skeleton.parents]
    names = list(skeleton.names)
    ends = sorted(skeleton.end_sites)
    pts = [pos]
    if ends:
        offsets = np.array([skeleton.end_sites[j] for j in ends], float)
        pts.append(pos[ends] + rot.rotate(quat[ends], offsets))
    for j in ends:
        parents.append(j)
        names.append(skeleton.names[j] + " (End Site)")
    children = [[] for _ in parents]
    for i, p in enumerate(parents):
        if p >= 0:
            children[p].append(i)
    return _Tree(parents, np.vstack(pts), names, skeleton.n_joints, children)


def _prune(tree: _Tree, kinds: list[str | None], scale: float) -> set[int]:
    """Nodes left after pruning the shortest leaf chains (helper chains first) down to five leaves.

    A leaf chain runs from a leaf up to (not including) the nearest node with another live child.
    Chains only grow as others are pruned, so a heap with lazily refreshed scores finds the
    shortest one each time.
    """
    parents = tree.parents
    link = np.zeros(len(parents))
    has_parent = np.array(parents) >= 0
    link[has_parent] = np.linalg.norm(tree.pos[has_parent] - tree.pos[np.array(parents)[has_parent]], axis=1) / scale
    link = link.tolist()
    # An End Site counts as body when its joint does (a head top beats the face bones).
    body = [kinds[n if n < tree.real else parents[n]] is None for n in range(len(parents))]
    live_kids = [len(c) for c in tree.children]
    alive = set(range(len(parents)))

    def chain_of(leaf: int) -> tuple[tuple, list[int]]:
        chain, n = [leaf], leaf
        while parents[n] >= 0 and live_kids[parents[n]] == 1:
            n = parents[n]
            chain.append(n)
        if parents[n] < 0:             # reaches the root without a branch: never pruned
            return (2, 0.0), chain
        return (int(any(body[c] for c in chain)), sum(link[c] for c in chain)), chain

    heap = []
    for leaf in (n for n in alive if live_kids[n] == 0):
        heapq.heappush(heap, (chain_of(leaf)[0], leaf))
    n_leaves = len(heap)
    while n_leaves > 5 and heap:
        score, leaf = heapq.heappop(heap)
        fresh, chain = chain_of(leaf)
        if fresh != score:
            heapq.heappush(heap, (fresh, leaf))
            continue
        if score[0] == 2:
            break
        alive.difference_update(chain)
        live_kids[parents[chain[-1]]] -= 1
        n_leaves -= 1
    return alive


def _first_split(tree: _Tree, alive: set[int], start: int) -> int:
    n = start
    while True:
        kids = [c for c in tree.children[n] if c in alive]
        if len(kids) != 1:
            return n
        n = kids[0]


def _leaves_under(tree: _Tree, alive: set[int], n: int) -> list[int]:
    """Alive leaves below ``n`` in depth-first order (iterative: input controls the depth)."""
    out, stack = [], [n]
    while stack:
        m = stack.pop()
        kids = [c for c in tree.children[m] if c in alive]
        if kids:
            stack.extend(reversed(kids))
        else:
            out.append(m)
    return out


def _path(tree: _Tree, top: int, leaf: int) -> list[int]:
    """Nodes strictly below ``top`` down to ``leaf`` (inclusive), top first."""
    out, n = [], leaf
    while n != top:
        out.append(n)
        n = tree.parents[n]
        if n < 0:
            raise ValueError("not an ancestor")
    return out[::-1]


class _Ctx:
    """Working state of one inference: the tree, name facts and the notes collected."""

    def __init__(self, skeleton: Skeleton):
        self.sk = skeleton
        self.tree = _tree(skeleton)
        toks = [name_tokens(n) for n in skeleton.names]
        self.tokens = toks
        self.kinds = [helper_kind(t) for t in toks] + [None] * (len(self.tree.parents) - skeleton.n_joints)
        self.sides = [side_of(t) for t in toks] + [None] * (len(self.tree.parents) - skeleton.n_joints)
        self.scale = float(np.ptp(self.tree.pos, axis=0).max()) or 1.0
        self.guesses: list[str] = []
        self.zero_length: set[int] = set()

    def name(self, n: int) -> str:
        return self.tree.names[n]

    def distinct(self, a: int, b: int) -> bool:
        return float(np.linalg.norm(self.tree.pos[a] - self.tree.pos[b])) > 1e-6 * self.scale

    def has_end(self, joint: int) -> bool:
        """Whether ``joint`` has an End Site away from it (Bandai's End Sites sit on their joints)."""
        end = self.sk.end_sites.get(joint)
        return end is not None and float(np.linalg.norm(end)) > 1e-6 * self.scale

    def candidates(self, chain: list[int], minimum: int, allow: tuple[str, ...] = ("helper",)) -> list[int]:
        """Real body joints of ``chain`` that start a segment of non-zero length (helpers skipped;
        when fewer than ``minimum`` remain, helpers of the ``allow`` kinds are taken too)."""
        for admitted in ((None,), (None,) + allow):
            cand = [n for n in chain if n < self.tree.real and self.kinds[n] in admitted]
            kept = [c for i, c in enumerate(cand)
                    if i + 1 == len(cand) or self.distinct(c, cand[i + 1])]   # zero-length links drop out
            if len(kept) >= minimum:
                self.zero_length.update(c for c in cand if c not in kept)
                if admitted != (None,):
                    self.guesses.append("took helper-named joints as body joints: "
                                        + ", ".join(self.name(c) for c in kept if self.kinds[c]))
                return kept
        return kept

    def tip(self, joint: int, chain: list[int]) -> str:
        """The tip of ``joint``'s segment along ``chain``: the next joint at another place, or "end"."""
        after = chain[chain.index(joint) + 1:]
        for n in after:
            if not self.distinct(n, joint):
                continue
            if n >= self.tree.real:     # an End Site: of this joint, or of a joint at the same place
                return TIP_END if self.tree.parents[n] == joint else TIP_PARENT
            return self.name(n)
        return TIP_END if self.has_end(joint) else TIP_PARENT


def _split_limbs(ctx: _Ctx, alive: set[int]) -> tuple[int, int, list[int], list[int], int]:
    """(hips, chest, [two leg leaves], [two arm leaves], head leaf) from the pruned tree."""
    tree = ctx.tree
    leaves = _leaves_under(tree, alive, 0)
    if len(leaves) < 5:
        ends = ", ".join(ctx.name(n) for n in leaves)
        raise RigError(f"found only {len(leaves)} limb end{'s' * (len(leaves) != 1)} ({ends}); a humanoid needs "
                       "a head, two hands and two feet")
    hips = _first_split(tree, alive, 0)
    groups = [_leaves_under(tree, alive, c) for c in tree.children[hips] if c in alive]
    upper = [g for g in groups if len(g) == 3]
    if len(upper) != 1:
        raise RigError(f"cannot tell legs from the upper body below '{ctx.name(hips)}': its limbs group as "
                       + "; ".join(", ".join(ctx.name(n) for n in g) for g in groups))
    legs = [n for g in groups if g is not upper[0] for n in g]
    top = next(c for c in tree.children[hips] if c in alive and _leaves_under(tree, alive, c) == upper[0])
    split = _first_split(tree, alive, top)
    parts = [_leaves_under(tree, alive, c) for c in tree.children[split] if c in alive]
    single = [g[0] for g in parts if len(g) == 1]
    if len(parts) == 2 and len(single) == 1:       # neck leaves below the arms' branch point
        head = single[0]
        arms = [n for g in parts if len(g) == 2 for n in g]
        chest = _first_split(tree, alive, next(c for c in tree.children[split] if c in alive
                                                and head not in _leaves_under(tree, alive, c)))
        return hips, chest, legs, arms, head
    if len(parts) != 3:
        raise RigError(f"cannot find the arms and the head above '{ctx.name(split)}'")
    head = _pick_head(ctx, split, single)
    return hips, split, legs, [n for n in single if n != head], head


@dataclass(frozen=True)
class LimbEnds:
    """The five limb ends and the split joints, from the topology alone (no rest geometry).

    Each end is (joint index, offset in that joint's frame): an End Site's offset, or zeros.
    """

    hips: int
    chest: int
    legs: tuple[tuple[int, np.ndarray], ...]
    arms: tuple[tuple[int, np.ndarray], ...]
    head: tuple[int, np.ndarray]


def limb_ends(skeleton: Skeleton) -> LimbEnds:
    """Hips, chest and the ends of the legs, arms and head (``RigError`` when the tree is not a
    humanoid's). Rest lengths only prune helper chains, and lengths do not depend on the pose."""
    ctx = _Ctx(skeleton)
    hips, chest, legs, arms, head = _split_limbs(ctx, _prune(ctx.tree, ctx.kinds, ctx.scale))

    def end(n: int) -> tuple[int, np.ndarray]:
        if n < ctx.tree.real:
            return n, np.zeros(3)
        j = ctx.tree.parents[n]
        return j, np.asarray(skeleton.end_sites[j], float)
    return LimbEnds(hips, chest, tuple(map(end, legs)), tuple(map(end, arms)), end(head))


def _pick_head(ctx: _Ctx, chest: int, tips: list[int]) -> int:
    """The head among three limbs from the chest: by name, else the odd one out by length."""
    named = [t for t in tips if any("head" in ctx.tokens[n] or "neck" in ctx.tokens[n]
                                    for n in _path(ctx.tree, chest, t) if n < ctx.tree.real)]
    if len(named) == 1:
        return named[0]
    lengths = [float(np.linalg.norm(ctx.tree.pos[t] - ctx.tree.pos[chest])) for t in tips]
    pairs = [(abs(lengths[a] - lengths[b]), 3 - a - b) for a, b in ((0, 1), (0, 2), (1, 2))]
    head = tips[min(pairs)[1]]
    ctx.guesses.append(f"head limb '{ctx.name(head)}' chosen as the odd one out by length (no head/neck names)")
    return head


def _leg_roles(ctx: _Ctx, chain: list[int], up: np.ndarray) -> dict[str, int]:
    """upleg, leg, foot (and toe) along a leg chain: thigh + shin = longest downward pair."""
    cand = ctx.candidates(chain, 3)
    pos = ctx.tree.pos
    ends = [pos[cand[i + 1]] if i + 1 < len(cand) else pos[chain[-1]] for i in range(len(cand))]
    seg = [ends[i] - pos[c] for i, c in enumerate(cand)]
    length = [float(np.linalg.norm(v)) for v in seg]
    down = [float(-(v @ up)) / (n or 1.0) for v, n in zip(seg, length)]
    best, best_len = None, -1.0
    for i in range(len(cand) - 2):
        if down[i] > 0.5 and down[i + 1] > 0.5 and length[i] + length[i + 1] > best_len:
            best, best_len = i, length[i] + length[i + 1]
    if best is None:
        raise RigError("no thigh and shin (two long downward segments) in the leg chain "
                       + " > ".join(ctx.name(c) for c in cand))
    roles = {"upleg": cand[best], "leg": cand[best + 1], "foot": cand[best + 2]}
    if best + 3 < len(cand):
        roles["toe"] = cand[best + 3]
    return roles


def _arm_roles(ctx: _Ctx, chain: list[int]) -> dict[str, int]:
    """shoulder, arm, forearm, hand: the last four body joints of the arm chain."""
    cand = ctx.candidates(chain, 3)
    if len(cand) < 3:
        raise RigError("an arm chain needs upper arm, forearm and hand; found "
                       + (" > ".join(ctx.name(c) for c in cand) or "nothing"))
    if len(cand) > 4:
        ctx.guesses.append("extra arm joints left unmapped: " + ", ".join(ctx.name(c) for c in cand[:-4]))
    names = ("shoulder", "arm", "forearm", "hand")
    return dict(zip(names[4 - min(4, len(cand)):], cand[-4:]))


def _lca(tree: _Tree, a: int, b: int) -> int:
    seen = set()
    while a >= 0:
        seen.add(a)
        a = tree.parents[a]
    while b not in seen:
        b = tree.parents[b]
    return b


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _name_side(ctx: _Ctx, path: list[int]) -> str | None:
    votes = {ctx.sides[n] for n in path if n < ctx.tree.real and ctx.sides[n]}
    return votes.pop() if len(votes) == 1 else None


def _order_pair(ctx: _Ctx, paths: list[list[int]], points: list[np.ndarray], left: np.ndarray | None,
                what: str) -> int | None:
    """Index (0/1) of the left one of a pair of limbs: by names, else by ``left``; None if neither."""
    votes = [_name_side(ctx, p) for p in paths]
    by_names = votes.index("L") if sorted(v or "" for v in votes) == ["L", "R"] else None
    by_geo = None
    if left is not None:
        d = [float(p @ left) for p in points]
        if abs(d[0] - d[1]) > 1e-3 * ctx.scale:
            by_geo = int(d[1] > d[0])
    if by_names is not None:
        if by_geo is not None and by_geo != by_names:
            ctx.guesses.append(f"the {what} names put left on the figure's right at rest (facing from the feet); "
                               "followed the names")
        return by_names
    if by_geo is not None:
        ctx.guesses.append(f"no left/right in the {what} names: sides taken from the rest geometry")
    return by_geo


def _snap(v: np.ndarray, what: str, ctx: _Ctx) -> str:
    i = int(np.argmax(np.abs(v)))
    if abs(v[i]) < np.cos(np.radians(20)):
        ctx.guesses.append(f"the figure's {what} is {np.degrees(np.arccos(min(1.0, abs(v[i])))):.0f} deg off the "
                           f"nearest axis; took that axis")
    return ("+" if v[i] > 0 else "-") + "xyz"[i]


def _forward_from_feet(ctx: _Ctx, legs: list[dict[str, int]], paths: list[list[int]], up: np.ndarray):
    """Facing at rest: the horizontal ankle -> toe direction of both feet, or None when unclear."""
    hs = []
    for roles, path in zip(legs, paths):
        foot = roles["foot"]
        nxt = next((n for n in path[path.index(foot) + 1:] if ctx.distinct(n, foot)), None)
        if nxt is None:
            return None
        v = ctx.tree.pos[nxt] - ctx.tree.pos[foot]
        h = v - (v @ up) * up
        if np.linalg.norm(h) < 0.3 * np.linalg.norm(v):
            return None
        hs.append(_unit(h))
    return _unit(hs[0] + hs[1]) if float(hs[0] @ hs[1]) > 0.5 else None


def _head_roles(ctx: _Ctx, chain: list[int]) -> tuple[int, int, str | int | None]:
    """(neck, head, head top: "end" | joint index | None) along the chest -> head chain."""
    cand = ctx.candidates(chain, 2)
    if len(cand) < 2:
        raise RigError("cannot place the neck and the head on the chain "
                       + " > ".join(ctx.name(n) for n in chain))
    head = cand[-1]
    if ctx.has_end(head):
        return cand[0], head, TIP_END
    for n in chain[chain.index(head) + 1:]:
        if n < ctx.tree.real and set(ctx.tokens[n]) & TOP_TOKENS and ctx.distinct(n, head):
            return cand[0], head, n
    return cand[0], head, None


def _spine_roles(ctx: _Ctx, chain: list[int]) -> dict[str, int]:
    """spine, spine1, spine2 from the joints between the hips and the chest (chain ends at the chest)."""
    mids = ctx.candidates(chain, 1)[:-1]
    chest = chain[-1]
    if not mids:
        return {"spine": chest}
    roles = {"spine": mids[0], "spine2": chest}
    if len(mids) >= 2:
        roles["spine1"] = mids[len(mids) // 2]
    return roles


def _sides(ctx: _Ctx, legs: list[dict], leg_paths: list[list[int]], arms: list[dict], arm_paths: list[list[int]],
           up: np.ndarray) -> tuple[int, int, np.ndarray]:
    """(index of the left leg, of the left arm, facing direction): names first, then the feet, then
    whichever pair is known tells the other's sides."""
    pos = ctx.tree.pos
    forward = _forward_from_feet(ctx, legs, leg_paths, up)
    left = _unit(np.cross(up, forward)) if forward is not None else None
    li = _order_pair(ctx, leg_paths, [pos[r["upleg"]] for r in legs], left, "leg")
    ai = _order_pair(ctx, arm_paths, [pos[r["arm"]] for r in arms], left, "arm")
    if li is None and ai is None:
        raise RigError("cannot tell left from right: no side in the names ("
                       + ", ".join(ctx.name(legs[k]["upleg"]) for k in (0, 1)) + ") and no feet pointing forward")
    if li is None or ai is None:
        (known, k, key), (other, what, okey) = (((legs, li, "upleg"), (arms, "arm", "arm")) if li is not None
                                                else ((arms, ai, "arm"), (legs, "leg", "upleg")))
        ref = pos[known[k][key]] - pos[known[1 - k][key]]
        idx = _order_pair(ctx, [[], []], [pos[r[okey]] for r in other], _unit(ref - (ref @ up) * up), what)
        if idx is None:
            raise RigError(f"cannot tell the left {what} from the right one: "
                           + ", ".join(ctx.name(r[okey]) for r in other))
        li, ai = (li, idx) if li is not None else (idx, ai)
    left_vec = pos[legs[li]["upleg"]] - pos[legs[1 - li]["upleg"]] + pos[arms[ai]["arm"]] - pos[arms[1 - ai]["arm"]]
    left_vec = _unit(left_vec - (left_vec @ up) * up)
    return li, ai, _unit(np.cross(left_vec, up))


def _infer(skeleton: Skeleton, posed: str = "") -> Inference:
    ctx = _Ctx(skeleton)
    tree = ctx.tree
    alive = _prune(tree, ctx.kinds, ctx.scale)
    hips, chest, leg_leaves, arm_leaves, head_leaf = _split_limbs(ctx, alive)
    pos = tree.pos
    up = _unit(pos[head_leaf] - pos[leg_leaves].mean(axis=0))
    leg_paths = [_path(tree, hips, leaf) for leaf in leg_leaves]
    legs = [_leg_roles(ctx, p, up) for p in leg_paths]
    arm_paths = [_path(tree, chest, leaf) for leaf in arm_leaves]
    arms = [_arm_roles(ctx, p) for p in arm_paths]
    li, ai, facing = _sides(ctx, legs, leg_paths, arms, arm_paths, up)
    found = {"hips": hips}
    found.update(_spine_roles(ctx, _path(tree, hips, chest)))
    head_base = _lca(tree, head_leaf, arm_leaves[0])
    head_chain = _path(tree, head_base, head_leaf)
    found["neck"], found["head"], head_top = _head_roles(ctx, head_chain)
    tips: dict[str, str] = {"head": TIP_END if head_top == TIP_END else
                            ctx.name(head_top) if head_top is not None else TIP_PARENT}
    for side, k in (("left", 0), ("right", 1)):
        leg, path = legs[li if k == 0 else 1 - li], leg_paths[li if k == 0 else 1 - li]
        found.update({f"{side}_{r}": j for r, j in leg.items()})
        last = leg.get("toe", leg["foot"])
        tips[f"{side}_{'toe' if 'toe' in leg else 'foot'}"] = ctx.tip(last, path)
        arm, path = arms[ai if k == 0 else 1 - ai], arm_paths[ai if k == 0 else 1 - ai]
        found.update({f"{side}_{r}": j for r, j in arm.items()})
        tips[f"{side}_hand"] = ctx.tip(arm["hand"], path)
    return _finish(ctx, found, tips, up, facing, head_top, posed)


def _finish(ctx: _Ctx, found: dict[str, int], tips: dict[str, str], up: np.ndarray, facing: np.ndarray,
            head_top, posed: str) -> Inference:
    sk = ctx.sk
    up_s, fwd_s = _snap(up, "up direction", ctx), _snap(facing, "facing", ctx)
    if up_s[1] == fwd_s[1]:
        raise RigError("the figure's facing and up directions coincide; cannot orient it")
    lookup = {}
    for i, n in enumerate(sk.names):
        lookup.setdefault(normalize_name(n), []).append(i)
    for c, j in found.items():
        if len(lookup[normalize_name(sk.names[j])]) > 1:
            twins = ", ".join(sk.names[i] for i in lookup[normalize_name(sk.names[j])])
            raise RigError(f"joints {twins} have the same name after normalising; cannot map {c} by name")
    stature = standing_height(sk, found, np.array(SIGNED_AXES[up_s], float), head_top)
    scale, _ = infer_unit(stature.height_units)
    joints = {c: sk.names[found[c]] for c in CANONICAL_JOINTS if c in found}
    mapped = set(found.values())
    helpers = tuple(sk.names[i] for i in range(sk.n_joints) if ctx.kinds[i] and i not in mapped)
    n = len(ctx.guesses)
    source = "the skeleton and its posed frames" if posed else "the skeleton"
    description = (f"inferred from {source} ({len(joints)} roles, {n} guess{'es' * (n != 1)}; "
                   "`fva mocap map FILE` shows them)")
    rig = {"name": INFERRED, "description": description, "up_axis": up_s[1] if up_s[1] in "yz" else "z",
           "up": up_s, "forward": fwd_s, "unit_scale_m": scale}
    # Feet and toes take their rest frames as the canonical ones, as in rigs/cmu_mb.toml: a capture's
    # zero pose stands on flat feet whichever way its ankle -> toe segment points (docs/legs_rest.md).
    rig["rest_frames"] = [c for c in FEET_AND_TOES if c in joints]
    if posed:
        # The rest is the mean posture of the posed frames (retarget.posed): its head looks the way
        # the actor carried it, which stands in for level as a capture's calibration pose does.
        rig["rest_pose"] = REST_POSED
        rig["rest_frames"] = ["head"] + rig["rest_frames"]
    rig_map = RigMap(name=INFERRED, joints=joints, tips=dict(tips), up_axis=rig["up_axis"], unit_scale_m=scale,
                     description=description, data={"rig": rig, "joints": joints, "tips": dict(tips)},
                     rest_frames=frozenset(rig["rest_frames"]), posed_rest=bool(posed))
    assert REQUIRED_JOINTS <= set(joints)
    zero = tuple(sk.names[i] for i in sorted(ctx.zero_length - mapped))
    return Inference(rig_map, joints, tuple(ctx.guesses), helpers, up_s, fwd_s, scale,
                     round(stature.height_units * scale, 4), stature.method, dict(tips), zero, posed)


# ----------------------------------------------------------------------------- cache, entry point

_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 256


def _key(skeleton: Skeleton) -> tuple:
    ends = tuple((j, np.asarray(v, float).tobytes()) for j, v in sorted(skeleton.end_sites.items()))
    return (skeleton.names, skeleton.parents.tobytes(), skeleton.offsets.tobytes(),
            skeleton.rest_rotations.tobytes(), ends)


def infer_map(skeleton: Skeleton, *, where: str = "", posed: str = "") -> Inference:
    """The canonical roles of ``skeleton`` inferred from topology, names and rest geometry (cached).

    posed : set by ``retarget.posed`` when ``skeleton`` is a motion's skeleton re-expressed on a
        rest read from its posed frames (which frames); the map then says ``rest_pose = "posed"``.
    Raises ``RigError`` naming what could not be placed.
    """
    key = _key(skeleton) + (posed,)
    if key not in _CACHE:
        try:
            _CACHE[key] = _infer(skeleton, posed)
        except RigError as exc:
            _CACHE[key] = exc.message
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    _CACHE.move_to_end(key)
    hit = _CACHE[key]
    if isinstance(hit, str):
        raise RigError(f"automatic mapping failed: {hit}", path=where or None)
    return hit


def _q(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def rig_toml(inf: Inference, name: str = INFERRED, source: str = "") -> str:
    """The inferred map as an editable rig TOML (the format of ``rigs/cmu_mb.toml``)."""
    rig = inf.rig_map.data["rig"]
    out = [f"# Rig map inferred by `fva mocap map`{' from ' + source if source else ''}.",
           "# Check the roles below, fix any that are wrong, and keep this file under rigs/ to reuse it.",
           f"# Figure: {inf.height_m:.3f} m tall ({inf.height_method}); unit {unit_name(inf.unit_scale_m)} "
           "inferred from proportions.",
           f"# At rest the figure's up is {inf.up} and it faces {inf.forward} (file axes)."]
    if inf.rest_pose:
        out += [f"# {inf.rest_pose[:1].upper()}{inf.rest_pose[1:]}.",
                "# rest_pose = \"posed\": every file this map fits gets its rest from its own posed frames."]
    out += [f"# Guess: {g}" for g in inf.guesses] or ["# No guesses: names, topology and rest geometry agreed."]
    out += ["", "[rig]", f"name = {_q(name)}", f"description = {_q(rig['description'])}",
            f"up_axis = {_q(rig['up_axis'])}", f"up = {_q(rig['up'])}", f"forward = {_q(rig['forward'])}",
            f"unit_scale_m = {rig['unit_scale_m']!r}"]
    if rig.get("rest_pose"):
        out.append(f"rest_pose = {_q(rig['rest_pose'])}")
    out += ["rest_frames = [" + ", ".join(_q(c) for c in rig.get("rest_frames", [])) + "]", "", "[joints]"]
    out += [f"{c} = {_q(n)}" for c, n in inf.roles.items()]
    out += ["", "[tips]", "# Where each segment's direction is measured to: a joint, \"end\" (End Site) or "
            "\"parent\" (continue the parent segment)."]
    out += [f"{c} = {_q(t)}" for c, t in sorted(inf.tips.items(), key=lambda kv: CANONICAL_JOINTS.index(kv[0]))]
    for title, joints in (("Helper joints left unmapped (twist, roll, RIGMESH, face, fingers)", inf.helpers),
                          ("Zero-length links left unmapped (the next joint, at the same place, has the role)",
                           inf.zero_length)):
        if joints:
            out += ["", f"# {title}:"] + ["#   " + ", ".join(joints[i:i + 8]) for i in range(0, len(joints), 8)]
    return "\n".join(out) + "\n"
