"""The live AR runtime (``fva scenario live``): the scenario's BFSM, navigation, cues, motion and gaze
stepped in real time and streamed to a three.js page in a browser or a WebXR headset.

- ``session``: one live run -- the same ``sim.simulate.Simulator`` and ``sim.stream.AgentStream``
  as ``scenario simulate``/``render``, stepped one step per tick, commands from the operator, the
  viewer's head as the gaze target; the session log (``log``).
- ``server``: aiohttp serving the page (``web/live/``, three.js and iwer from ``web/node_modules``)
  and the character, and a WebSocket per page: frames out, head poses and operator commands in.
- ``character``: the character as glTF for the page, exported once by Blender in a child process
  (``blender.export.export_rest_character``) and cached.

Layer: above ``sim`` and ``blender`` (it runs a Blender export job, as ``stimuli`` does), below
``cli``. The server process itself never imports bpy: the export runs in a fresh interpreter.
"""
