"""``fva scenario live``: check, export the character (cached), start the session and the server."""
from __future__ import annotations

from pathlib import Path

from fva_blender.errors import FVAError


def skeleton_of(rig, facts: dict):
    """The (Skeleton, RigMap) the server poses: the built-in's numpy rig, else the exported bones."""
    from fva_blender.core.skeleton import Skeleton
    from fva_blender.retarget.detect import detect_map
    from fva_blender.sim.pipeline import rig_skeleton

    found = rig_skeleton(rig)
    if found is not None:
        if list(found[0].names) != list(facts["bones"]):
            raise FVAError(f"the exported character's bones differ from rig '{rig}'; delete the cache and retry")
        return found
    sk = Skeleton(tuple(facts["bones"]), facts["parents"], facts["offsets"], facts["rest_rotations"])
    return sk, detect_map(sk, where=str(rig))


def ssl_context(cert: Path | None, key: Path | None):
    if cert is None and key is None:
        return None
    if cert is None or key is None:
        raise FVAError("HTTPS needs both --cert and --key")
    import ssl

    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        ctx.load_cert_chain(str(cert), str(key))
    except (OSError, ssl.SSLError) as exc:
        raise FVAError(f"cannot load the certificate: {exc}", path=cert) from None
    return ctx


def run_live(scene, variant: str, *, rig: str = "default", library=None, n_tasks=None, host: str = "127.0.0.1",
             port: int = 8765, log=None, cache=None, cert=None, key=None, echo=print) -> None:
    from fva_blender.live.character import ensure_character
    from fva_blender.live.server import Hub, check_web, serve
    from fva_blender.live.session import LiveSession
    from fva_blender.sim.load import load_scenario

    check_web()
    sc = load_scenario(scene)                      # a bad scene fails before Blender does any work
    sc.variant(variant)
    ctx = ssl_context(cert, key)
    glb, facts = ensure_character(rig, cache, echo=echo)
    echo(f"character: {glb} ({'cached' if facts['cached'] else 'exported in %.1f s' % facts['wall_s']})")
    skeleton, rig_map = skeleton_of(rig, facts)
    session = LiveSession(scene, variant, rig=str(rig), skeleton=skeleton, rig_map=rig_map, library=library,
                          n_tasks=n_tasks, log=log)
    if log is not None:
        echo(f"log: {Path(log).resolve()}")
    serve(Hub(session, glb, facts, echo=echo), host, port, ssl_context=ctx, echo=echo)
