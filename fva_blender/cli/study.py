"""``fva study``: web study bundle, balanced assignment, validation table and AR-study analysis."""
from __future__ import annotations

import json
from pathlib import Path

import click

from fva_blender.cli.params import FiniteFloat, WholeNumber
from fva_blender.errors import StudyError
from fva_blender.io.checks import INT64_MAX, MAX_CSV_BYTES, decode_utf8, read_bytes

PATH = click.Path(dir_okay=False, path_type=Path)


@click.group()
def study() -> None:
    """From a rendered stimulus set to a web study, and from its responses to the paper's tables.

    \b
      fva study assign renders/set/manifest.json --per-participant 10 --min-responses 10 -o assignment.json
      fva study bundle renders/set/manifest.json --assignment assignment.json -o study/
      fva study collect ~/Downloads/fva-ratings-*.csv -o ratings.csv
      fva study validate ratings.csv --manifest renders/set/manifest.json --plots plots/
      fva study analyze ar_responses.csv --plots plots/
    """


def assignment_options(f):
    for deco in reversed([
        # Digits 0-9 and the sign here; the upper limits (a study of at most 10,000 participants...)
        # are checked, and named, by study.assign.
        click.option("--per-participant", "k", type=WholeNumber(1), default=10, show_default=True,
                     help="K: videos each participant sees (the paper: 10); at most the number of videos."),
        click.option("--min-responses", "m", type=WholeNumber(1), default=10, show_default=True,
                     help="M: responses every video gets at least (the paper: 10)."),
        click.option("--participants", type=WholeNumber(1), help="Listed participant slots p001...; default: the "
                     "fewest that give every video M responses."),
        click.option("--pids", type=PATH, help="File with one participant id per line for the listed slots."),
        click.option("--spare", type=WholeNumber(0), help="Extra slots for unknown or missing pids [default: as "
                     "many as listed, at least 10]."),
        click.option("--seed", type=WholeNumber(0, INT64_MAX), default=0, show_default=True,
                     help="Seed of the assignment (0..2^63-1)."),
    ]):
        f = deco(f)
    return f


def _assignment(stimuli, k, m, participants, pids, spare, seed):
    from fva_blender.study.assign import assign

    ids = None
    if pids is not None:
        raw = read_bytes(pids, error=StudyError, limit=MAX_CSV_BYTES, what="participant-id file")
        text = decode_utf8(raw, error=StudyError, path=pids)
        ids = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return assign(stimuli, per_participant=k, min_responses=m, seed=seed, pids=ids,
                  participants=participants, spare=spare)


@study.command("assign")
@click.argument("manifest", type=click.Path(path_type=Path))
@assignment_options
@click.option("-o", "--output", required=True, type=PATH, help="Assignment JSON to write.")
def assign_cmd(manifest, k, m, participants, pids, spare, seed, output) -> None:
    """Balanced, seeded assignment of MANIFEST's videos to participants.

    Each participant sees K videos in a random order; every video gets at least M responses over
    the listed participants, as evenly as possible (counts differ by at most 1). The L/R renderings
    of one pair (same group) count as one video; a participant sees one of them, and which agent
    is rated first alternates. The bundle reads a participant's list from ?pid=.
    """
    from fva_blender.io.atomic import write_text_atomic
    from fva_blender.io.manifest import read_stimulus_set

    stimuli = read_stimulus_set(manifest)
    a = _assignment(stimuli, k, m, participants, pids, spare, seed)
    write_text_atomic(output, json.dumps(a.to_dict(), indent=1))
    counts = a.counts()
    click.echo(f"{a.named} participants x {a.per_participant} videos; responses per video "
               f"{min(counts.values())}..{max(counts.values())} over {len(counts)} videos; "
               f"{len(a.slots) - a.named} spare slots; seed {seed}")
    click.echo(f"wrote {output}")


@study.command("bundle")
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Study folder to write (replaced if it holds an earlier bundle).")
@click.option("--assignment", "assignment_path", type=PATH,
              help="Assignment from `fva study assign`; default: made now from the options below.")
@assignment_options
@click.option("--title", help="Page title [default: 'How do these virtual agents come across?', or 'How do these "
              "walkers come across?' for a skeleton gait study].")
@click.option("--consent", type=PATH, help="HTML file with your consent text (replaces the placeholder).")
@click.option("--texts", type=PATH, help="JSON {key: text} overriding the page's wording (keys in docs/study.md).")
@click.option("--endpoint", help="URL the page POSTs the results to when hosted over http(s).")
@click.option("--completion-code", help="Code shown at the end (?cc= overrides it).")
@click.option("--redirect-url", help="URL opened at the end, {cc}/{pid} replaced (?redirect= overrides it).")
@click.option("--download", type=click.Choice(["always", "fallback", "never"]), default="always",
              show_default=True, help="Save the ratings CSV as a download: always, or only if the POST failed.")
@click.option("--attention-checks", type=WholeNumber(0, 100), default=1, show_default=True, metavar="N",
              help="Rating pages (of N videos spread over each participant's list) that include an instructed "
                   "statement (\"please choose Somewhat disagree here\"); the CSV's attention column says passed/failed.")
@click.option("--no-attention-check", is_flag=True, help="The same as --attention-checks 0.")
@click.option("--randomize-items", is_flag=True,
              help="Shuffle the order of the rating items per page, seeded per participant (the same on a reload).")
@click.option("--video-width", type=WholeNumber(16, 8192, unit="pixels"), help="Display width of the videos in pixels (default: native).")
@click.option("--jatos", is_flag=True, help="Load jatos.js and submit results to JATOS.")
@click.option("--web", "web_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Folder with package.json and node_modules (default: the repo's web/).")
def bundle_cmd(manifest, output, assignment_path, k, m, participants, pids, spare, seed, title, consent, texts,
               endpoint, completion_code, redirect_url, download, attention_checks, no_attention_check,
               randomize_items, video_width, jatos, web_dir) -> None:
    """Write a self-contained jsPsych 8 study for MANIFEST's videos into a folder.

    MANIFEST is the stimulus set's output folder, its manifest.json or its manifest.csv (a
    validation set or a skeleton gait study). Consent, instructions, demographics, then each
    participant's videos (replayable, "Video 3 of 6"), each followed by the seven friendliness
    items and the "unnatural" question per rated agent. Answers are kept in the browser as they
    are given (a reload resumes), download as a ratings CSV that `fva model fit` and `fva study
    validate` read, and are POSTed to --endpoint when hosted; a failed POST never redirects.
    Runs from file:// and any static host; no network.
    """
    from fva_blender.study.bundle import build_bundle, find_runtime
    from fva_blender.io.manifest import read_stimulus_set
    from fva_blender.study.webconfig import BundleOptions, load_texts

    find_runtime(web_dir)                     # the likeliest problem on a new machine: say it first
    stimuli = read_stimulus_set(manifest)
    opts = BundleOptions(title=title, consent_html=_read_text(consent), texts=load_texts(texts) if texts else None,
                         endpoint=endpoint, completion_code=completion_code, redirect_url=redirect_url,
                         attention_checks=0 if no_attention_check else attention_checks, download=download,
                         video_width=video_width, randomize_items=randomize_items, jatos=jatos)
    a = _bundle_assignment(stimuli, assignment_path, k, m, participants, pids, spare, seed)
    res = build_bundle(stimuli, output, a, opts, web_dir)
    for line in bundle_warnings(opts):
        click.echo(f"warning: {line}", err=True)
    click.echo(f"{res.n_videos} videos, {a.named} listed participants x {a.per_participant} videos "
               f"(+{res.n_slots - a.named} spare), jsPsych {res.runtime['jspsych']}")
    click.echo(f"wrote {res.folder}/ (open {res.index} or host the folder; see README.txt)")


def bundle_warnings(opts) -> list[str]:
    """What a researcher about to host the bundle should hear: a placeholder consent, no place for the data."""
    out = []
    if opts.consent_html is None:
        out.append("no --consent FILE.html: participants see the placeholder consent text (with a note to "
                   "researchers); use your approved consent form before running the study")
    if not opts.endpoint and not opts.jatos:
        where = ("the answers are lost unless the participant presses 'Save my answers'" if opts.download == "never"
                 else "the answers stay in each participant's Downloads folder (the page asks them to send the file)")
        out.append(f"no --endpoint or --jatos: hosted online, {where}; fine in a lab (file://), but to collect "
                   "online give --endpoint URL (see README.txt)")
    return out


def _bundle_assignment(stimuli, path, k, m, participants, pids, spare, seed):
    """The assignment file given with --assignment, or one made now (K capped at the set's size)."""
    from fva_blender.study.assign import read_assignment

    if path is not None:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StudyError(f"cannot read the assignment: {exc}", path=path) from None
        return read_assignment(doc, str(path))
    n_groups = len(stimuli.groups())
    if k > n_groups:
        click.echo(f"note: the set has {n_groups} videos, so each participant sees all {n_groups} "
                   f"(--per-participant {k})", err=True)
    return _assignment(stimuli, min(k, n_groups), m, participants, pids, spare, seed)


MAX_CONSENT_BYTES = 10_000_000     # a consent form is a page of HTML


def _read_text(path: Path | None) -> str | None:
    """The consent HTML: a regular file (not /dev/zero, not a folder) of at most MAX_CONSENT_BYTES, UTF-8."""
    if path is None:
        return None
    raw = read_bytes(path, error=StudyError, limit=MAX_CONSENT_BYTES, what="consent file")
    return decode_utf8(raw, error=StudyError, path=path)


@study.command("collect")
@click.argument("results", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", required=True, type=PATH, help="Merged ratings CSV to write.")
@click.option("--exclude-failed-attention", is_flag=True, help="Leave out participants who failed the attention check.")
def collect_cmd(results, output, exclude_failed_attention) -> None:
    """Merge the study's result files (CSV downloads, JSON POST bodies, or folders of them) into one
    ratings CSV for `fva model fit` and `fva study validate`.

    Each file is checked; a participant found in two different files is an error, an identical
    second copy (from "Save my answers") is skipped.
    """
    from fva_blender.friendliness.ratings import parse_ratings
    from fva_blender.io.atomic import write_text_atomic
    from fva_blender.study.collect import collect

    got = collect(list(results), exclude_failed_attention)
    text = got.csv_text()
    parse_ratings(text, str(output))              # the merged file must read as one study
    write_text_atomic(output, text)
    click.echo(f"{len(got.participants) - len(got.excluded)} participants, {len(got.rows)} rows"
               + (f"; skipped {_copies(len(got.duplicates))}" if got.duplicates else "")
               + (f"; excluded (attention check failed): {', '.join(got.excluded)}" if got.excluded else ""))
    click.echo(f"wrote {output}")


def _copies(n: int) -> str:
    return "1 identical copy" if n == 1 else f"{n} identical copies"


@study.command("validate")
@click.argument("ratings", type=PATH)
@click.option("--manifest", required=True, type=click.Path(path_type=Path),
              help="The stimulus set's manifest.json: f_pred per rated agent.")
@click.option("--tolerance", type=FiniteFloat(0.0, 1.0), default=0.1, show_default=True,
              help="A single-value f_pred holds when |f_obtained - f_pred| <= this.")
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON.")
@click.option("--plots", type=click.Path(file_okay=False, path_type=Path),
              help="Write validation.png/.svg and f_distribution.png/.svg into this folder "
                   "(at most 60 agents a chart).")
def validate_cmd(ratings, manifest, tolerance, as_json, plots) -> None:
    """The validation table: per rated agent, f_obtained (Eq 1-2) against f_pred, as predicted or not.

    Also Cronbach's alpha, the gender t-tests and the mean unnaturalness. RATINGS is the ratings
    CSV (docs/ratings_format.md) whose stimulus column holds the manifest's rating ids.
    """
    from fva_blender.io.manifest import read_stimulus_set
    from fva_blender.study.ratings_in import read_ratings_fast
    from fva_blender.study.report import validation_json, validation_table
    from fva_blender.study.validation import validate

    v = validate(read_ratings_fast(ratings), read_stimulus_set(manifest), tolerance)
    click.echo(json.dumps(validation_json(v), indent=2) if as_json else validation_table(v))
    if plots:
        from fva_blender.study.plots import MAX_PLOTTED_AGENTS, plot_f_distribution, plot_validation

        written = plot_validation(v, plots / "validation") + plot_f_distribution(v, plots / "f_distribution")
        click.echo(f"plots: {', '.join(str(p) for p in written)}", err=as_json)
        if len(v.rows) > MAX_PLOTTED_AGENTS:
            click.echo(f"plots: each chart shows the first {MAX_PLOTTED_AGENTS} of {len(v.rows)} agents (in its "
                       "order: by f_pred, by f_obtained); the table has every one", err=True)


@study.command("analyze")
@click.argument("responses", type=PATH)
@click.option("--block", default="participant,model", show_default=True,
              help="Friedman blocks: participant,model or participant.")
@click.option("--baseline", help="Condition A of the improvement (default: the first in the file).")
@click.option("--treatment", help="Condition B (default: the next one).")
@click.option("--scale-min", type=FiniteFloat(-1e6, 1e6), default=1.0, show_default=True)
@click.option("--scale-max", type=FiniteFloat(-1e6, 1e6), default=7.0, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print JSON: measure, mean, sd, improvement_pct, chi2, p_value.")
@click.option("--plots", type=click.Path(file_okay=False, path_type=Path),
              help="Write measures.png/.svg into this folder (at most 40 measures and 5 conditions drawn).")
def analyze_cmd(responses, block, baseline, treatment, scale_min, scale_max, as_json, plots) -> None:
    """Compare conditions per measure, as in the paper's AR study (Tables 3-4).

    RESPONSES is long format: participant,model,condition,measure,value (item means on the
    scale). Per measure: mean and SD per condition, improvement (mean_B - mean_A) / (max - min)
    in percent, and the Friedman test (tie-corrected; works for two conditions) over blocks.
    """
    from fva_blender.study.analysis import analyze
    from fva_blender.study.report import analysis_json, analysis_table
    from fva_blender.study.responses import read_responses

    if not scale_max > scale_min:
        raise StudyError(f"--scale-max {scale_max:g} must be above --scale-min {scale_min:g}")
    scale = (scale_min, scale_max)
    results = analyze(read_responses(responses, scale), block=tuple(b.strip() for b in block.split(",") if b.strip()),
                      baseline=baseline, treatment=treatment, scale=scale)
    if as_json:
        click.echo(analysis_json(str(responses), scale, block, results))
    else:
        click.echo(analysis_table(results, scale))
    if plots:
        from fva_blender.study.plots import plot_measures, plotted_share

        written = plot_measures(results, plots / "measures", scale)
        click.echo(f"plots: {', '.join(str(p) for p in written)}", err=as_json)
        n_measures, all_measures, n_conds, all_conds = plotted_share(results)
        if (n_measures, n_conds) != (all_measures, all_conds):
            click.echo(f"plots: the chart shows the first {n_measures} of {all_measures} measures and the first "
                       f"{n_conds} of {all_conds} conditions (in the file's order); the table has every one",
                       err=True)
