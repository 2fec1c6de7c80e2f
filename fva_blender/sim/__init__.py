"""Scenarios: a declarative BFSM (Menge-like), global + local navigation, scenario -> timeline (numpy).

- ``scenario``: the TOML scenario file read into frozen dataclasses, validated (errors name file and key).
- ``geometry``: walkable area, static obstacles inflated by the agent radius, clearances.
- ``navigation``: the roadmap (visibility graph, shortest paths) and ORCA through ``pyrvo`` (RVO2).
- ``bfsm``: the behavioural finite state machine B(t, E), stepped for all agents at once.
- ``simulate``: the loop that turns a scenario and a variant into a ``Timeline``.
- ``timeline``: per-step records, the summary and the JSON form.
- ``synthesis``: the timeline as a motion on a rig (gait by distance, idle, gestures, gaze).
- ``plot``: top-down trajectory plot; ``variants``: the paper's four variants as batch jobs.
"""
