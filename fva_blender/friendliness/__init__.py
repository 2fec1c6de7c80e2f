"""The paper's friendliness model (Sections 4.1-4.5, 5.4-5.6).

- ``ratings``: read and check a ratings CSV (long format, the seven friendliness items).
- ``stats``: Eq 1-2 per gait, (f - 1) / 6, Cronbach's alpha, the gender t-test, unnaturalness.
- ``library``: the gait library TOML (f per gait file, with its source and provenance).
- ``model``: f -> gait, hand gesture, head gesture, gaze flag (Eq 3-5); ``decide``.
- ``estimate``: f *estimated* from gait features for gaits nobody has rated.
- ``fitting``: build the library from ratings (``fit``) or features (``estimate``).
- ``synthetic``: a seeded, clearly labelled synthetic ratings study for tests and demos.

Import from the submodules; this package imports nothing heavy (``stats`` pulls in scipy).
"""
