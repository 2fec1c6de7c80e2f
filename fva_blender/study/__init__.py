"""From a rendered stimulus set to a web study and back (paper Sections 4.1, 4.5 and 6).

- the stimulus-set manifest is read with ``fva_blender.io.manifest`` (the module the batch writes
  it with): ``read_stimulus_set`` takes the output folder, ``manifest.json`` or ``manifest.csv``.
- ``assign``: seeded, balanced assignment of videos to participants (K each, >= M per video).
- ``webconfig``, ``bundle``, ``exports``: the self-contained jsPsych 8 study folder.
- ``collect``: merge the per-participant result files into one ratings CSV.
- ``validation``: f_obtained against f_pred per rated agent (the paper's validation table).
- ``responses``, ``analysis``: the AR study's comparison (means, SDs, improvement, Friedman test).
- ``columns``, ``ratings_in``: vectorised CSV reading (the ratings fast path defers to
  ``friendliness.ratings`` for anything unusual, so the rules and messages stay there).
- ``report``: tables for people; ``plots``: matplotlib figures (PNG and SVG).

Nothing here imports bpy.
"""
