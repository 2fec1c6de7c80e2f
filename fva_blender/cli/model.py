"""``fva model``: the friendliness model: fit f from ratings, estimate it from gaits, pick cues."""
from __future__ import annotations

import json
from pathlib import Path

import click

import fva_blender
from fva_blender.cli.params import WholeNumber
from fva_blender.io.checks import INT64_MAX, check_outputs

DEFAULT_LIBRARY = Path(fva_blender.__file__).resolve().parents[1] / "mocap" / "gaits.toml"


def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "n/a" if x is None else format(x, spec)


@click.group()
def model() -> None:
    """Friendliness model (paper Eq 1-5): gait library from ratings or estimates, f -> cues."""


@model.command()
@click.argument("ratings", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--gaits", "gaits_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder of the rated gait files; a stimulus names the file <stimulus>.bvh.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Gait library TOML to write; entries already there for unrated gaits are kept.")
def fit(ratings: Path, gaits_dir: Path, output: Path) -> None:
    """Fit each gait's friendliness f from the ratings CSV RATINGS (Eq 1-2) into a gait library.

    Prints Cronbach's alpha, Welch's t-test of female vs male per-response scores and the mean
    unnaturalness. Nothing is written if any row is malformed.
    """
    from fva_blender.friendliness.fitting import fit_gaits, gait_files
    from fva_blender.friendliness.library import write_library

    check_outputs([output], [ratings, *gait_files(gaits_dir).values()])   # the library is read and rewritten
    res = fit_gaits(ratings, gaits_dir, output)
    write_library(res.library, output)
    _report_fit(res)
    click.echo(f"wrote {output}")


MIN_RATERS = 10   # the paper collected at least 10 responses per gait


def _report_fit(res) -> None:
    """Print a fit's study statistics and the resulting library (``res``: a ``FitResult``)."""
    s = res.summary
    click.echo(f"{s.n_responses} responses from {s.n_participants} participants on {len(s.stimuli)} gaits")
    click.echo(f"Cronbach's alpha (7 items) = {_fmt(s.alpha)}")
    for test, per in ((s.gender_test, "response"), (s.gender_test_participants, "participant")):
        if test.t is None:
            click.echo(f"gender t-test per {per}: not run ({test.note}; {test.n_female} female, "
                       f"{test.n_male} male)")
        else:
            click.echo(f"gender (Welch's t-test, female - male, per {per}): t = {test.t:.3f}, "
                       f"p = {test.p:.3f}, df = {test.dof:.1f} ({test.n_female} female, {test.n_male} male)")
    click.echo(f"mean unnaturalness (1-7) = {_fmt(s.unnatural_mean, '.2f')} over {s.n_unnatural} responses")
    fitted = s.by_stimulus()
    click.echo(f"{'gait':<28} {'f':>6} {'raters':>6} {'unnat':>5}  source")
    for e in sorted(res.library.entries, key=lambda e: e.name):
        unnat = fitted[e.name].unnatural_mean if e.name in fitted else None
        click.echo(f"{e.name:<28} {e.f:6.3f} {e.n_raters:6d} {_fmt(unnat, '5.2f'):>5}  {e.source}")
    few = [st.stimulus for st in s.stimuli if st.n_raters < MIN_RATERS]
    if few:
        click.echo(f"note: fewer than {MIN_RATERS} raters (the paper's minimum) for {', '.join(few)}")
    if res.unrated_absent:
        click.echo(f"not rated and not in the library: {', '.join(res.unrated_absent)} "
                   f"(run `fva model estimate` to give them an estimate)")


@model.command()
@click.option("--gaits", "gaits_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder of gait BVH files.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Gait library TOML to write; gaits that already have ratings keep them.")
def estimate(gaits_dir: Path, output: Path) -> None:
    """ESTIMATE f from gait features for every gait BVH (source = "estimate"; not a measurement)."""
    from fva_blender.friendliness.fitting import estimate_gaits, gait_files
    from fva_blender.friendliness.library import write_library

    check_outputs([output], gait_files(gaits_dir).values())
    library, rated = estimate_gaits(gaits_dir, output)
    write_library(library, output)
    click.echo(f"{'gait':<28} {'f':>6}  {'source':<8} speed stride arm_swing   head   lean")
    for e in sorted(library.entries, key=lambda e: e.name):
        ft = e.provenance.get("features", {}) if e.source == "estimate" else {}
        cols = " ".join(f"{ft.get(k, float('nan')):>{w}.2f}" for k, w in
                        (("speed_m_s", 5), ("stride_norm", 6), ("arm_swing_deg", 9),
                         ("head_pitch_deg", 6), ("torso_lean_deg", 6)))
        click.echo(f"{e.name:<28} {e.f:6.3f}  {e.source:<8} {cols if ft else ''}")
    if rated:
        click.echo(f"kept ratings (not replaced by estimates): {', '.join(rated)}")
    click.echo(f"wrote {output} (estimates are heuristics from gait features, not perceived friendliness)")


@model.command("synth-ratings")
@click.option("--library", "library_path", type=click.Path(dir_okay=False, path_type=Path),
              default=DEFAULT_LIBRARY, show_default="mocap/gaits.toml in the repo",
              help="Gait library whose f values the synthetic raters' latent levels follow.")
@click.option("--participants", type=WholeNumber(1, 100000), default=68, show_default=True)
@click.option("--per-participant", type=WholeNumber(1, 1000), default=10, show_default=True,
              help="Gaits each synthetic participant rates (a random subset, as in the paper).")
@click.option("--seed", type=WholeNumber(0, INT64_MAX), default=0, show_default=True)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path))
def synth_ratings(library_path: Path, participants: int, per_participant: int, seed: int, output: Path) -> None:
    """Write a SYNTHETIC ratings CSV (random numbers, not perception data) for demos of `fit`."""
    from fva_blender.friendliness.library import load_library
    from fva_blender.friendliness.synthetic import synthetic_ratings_csv
    from fva_blender.io.atomic import write_text_atomic

    check_outputs([output], [library_path])
    library = load_library(library_path)
    text = synthetic_ratings_csv({e.name: e.f for e in library.entries}, n_participants=participants,
                                 per_participant=per_participant, seed=seed)
    write_text_atomic(output, text)
    click.echo(f"wrote {output}: SYNTHETIC ratings of {len(library.entries)} gaits by {participants} made-up "
               f"participants (seed {seed}); use only to try `fva model fit`, never as study data")


@model.command(context_settings={"ignore_unknown_options": True})   # `pick -1`: F, not an option
@click.argument("f", type=str)
@click.option("--library", "library_path", type=click.Path(dir_okay=False, path_type=Path),
              default=DEFAULT_LIBRARY, show_default="mocap/gaits.toml in the repo", help="Gait library TOML.")
@click.option("--json", "as_json", is_flag=True, help="Print the decision as JSON.")
def pick(f: str, library_path: Path, as_json: bool) -> None:
    """Decide gait, hand gesture, head gesture and eye contact for desired friendliness F in [0, 1]."""
    from fva_blender.friendliness.library import load_library
    from fva_blender.friendliness.model import check_f, decide

    f_des = check_f(f, "F")          # before reading the library: a bad F is the likelier mistake
    d = decide(f_des, load_library(library_path))
    if as_json:
        click.echo(json.dumps(dict(d.to_dict(), library=str(library_path)), indent=2))
        return
    click.echo(f"f_des    {d.f_des:g}\n"
               f"gait     {d.gait} ({d.gait_file}), f_j = {d.gait_f:.3f} ({d.gait_source}), "
               f"|f_j - f_des| = {d.delta_f:.3f}\n"
               f"m_hand   {d.m_hand}\n"
               f"m_head   {d.m_head}\n"
               f"xi_f     {int(d.xi_f)} ("
               + ("eye contact maintained unless the BFSM state vetoes it)" if d.xi_f else "no eye contact)"))
