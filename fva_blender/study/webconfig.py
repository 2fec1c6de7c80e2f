"""What the web study shows and records: items, scale, texts, the ``window.FVA_STUDY`` config.

All wording lives here as data (``TEXT``), so a study in another language replaces one JSON
object (``fva study bundle --texts FILE.json`` overrides any key). Item prompts use ``{Agent}``
/ ``{agent}`` for "The agent" or "the agent on the left".
"""
from __future__ import annotations

import html
import json
from dataclasses import dataclass
from pathlib import Path

from fva_blender.errors import StudyError
from fva_blender.friendliness.ratings import COLUMNS, ITEMS, UNNATURAL_ITEM
from fva_blender.io.checks import load_json

# The friendliness scale (paper Section 3.2) as statements rated for agreement on 7 points.
ITEM_PROMPTS = {it: f"{{Agent}} seems <b>{it}</b>." for it in ITEMS}
ITEM_PROMPTS[UNNATURAL_ITEM] = "The movement of {agent} looks <b>unnatural</b>."
SCALE_LABELS = ("Strongly disagree", "Disagree", "Somewhat disagree", "Neither agree nor disagree",
                "Somewhat agree", "Agree", "Strongly agree")
# What the demographics form's gender answers become in the ratings CSV (blank: not given).
GENDER_VALUES = {"female": "female", "male": "male", "other": "other", "none": ""}
CSV_COLUMNS = COLUMNS + ("age", "video", "side", "rating_position", "plays", "attention", "slot", "rt_ms")
PID_PARAMS = ("pid", "PROLIFIC_PID", "workerId", "participant")

TEXT = {
    "agree": "I agree and want to take part", "decline": "I do not agree",
    "declined": "<p>You did not consent, so the study ends here. Thank you for your interest; you can close this page.</p>",
    "next": "Continue", "previous": "Back", "loading": "Loading the videos...",
    "demographics": "A few questions about you:",
    "progress": "Video {n} of {of}",
    "replay": "Watch again", "continue": "Continue to the questions",
    "video_prompt": "Watch the video. You can watch it again as often as you like.",
    "video_prompt_pair": "Watch the two agents in the video. You can watch it again as often as you like.",
    "video_error": "This video cannot be played in your browser. Please continue.",
    "tap_to_play": "Press play to start the video.",
    "rate_single": "How do you see the agent in the video you just watched?",
    "rate_pair": "Now rate the agent on the <b>{side}</b> (the one not greyed out; agent {n} of {of}).",
    "subject_single": "the agent", "subject_pair": "the agent on the {side}",
    "side_left": "left", "side_right": "right", "side_center": "centre",
    "attention_prompt": "To show that you read each statement, please choose <b>{label}</b> here.",
    "resumed": "Welcome back. Your answers so far are kept: you continue where you left off.",
    "resume": "Continue",
    "thanks": "Thank you for taking part!", "code_is": "Your completion code:",
    "saved_online": "Your answers have been sent.",
    "post_failed": "Your answers could not be sent yet (the connection or the study's server failed). "
                   "Please keep this page open and press <b>Try again</b>; your completion code appears "
                   "once they are sent.",
    "post_failed_file": "If it keeps failing, press <b>Save my answers</b> and send the file to the researchers.",
    "retry": "Try again", "retrying": "Sending...",
    "saved_download": "Your answers were saved as a file in your downloads ({file}).",
    "send_file": "Please send this file to the researchers, as they asked you to.",
    "download_again": "Save my answers",
    "redirecting": "You will be taken back in a few seconds.", "redirect_link": "Continue now",
}
# A skeleton-only gait study (paper Section 4.1) shows a walking figure, not an agent.
SKELETON_TEXT = {
    "video_prompt": "Watch the walking figure. You can watch it again as often as you like.",
    "rate_single": "How do you see the walking figure in the video you just watched?",
    "subject_single": "the walking figure",
}
DEFAULT_TITLE = "How do these virtual agents come across?"
SKELETON_TITLE = "How do these walkers come across?"
ATTENTION_ANSWER = 3          # the attention statement asks for this scale point ("Somewhat disagree")

DEFAULT_CONSENT = """<div class="fva-consent"><h2>{title}</h2>
<p>In this study you will watch {n} short videos of {what} and say how you see them.
It takes about {minutes} minutes. There are no right or wrong answers.</p>
<p>Taking part is voluntary; you can stop at any time by closing the page. We record your answers,
your age and gender, and no other personal information. The answers are used for research only.</p>
<p><i>Researchers: replace this text with your approved consent form (<code>fva study bundle --consent FILE.html</code>).</i></p>
<p>Do you agree to take part?</p></div>"""

INSTRUCTIONS = (
    "<div class='fva-consent'><h3>What you will do</h3><p>You will see {n} videos, one after another. "
    "Each video plays once by itself; press <b>Watch again</b> as often as you like, then "
    "<b>Continue to the questions</b>.</p><p>After each video you say how much you agree with a few "
    "statements about {subject}, from <i>Strongly disagree</i> to <i>Strongly agree</i>.{pairs}</p>"
    "<p>Your answers are kept in this browser as you go: if the page is closed or reloaded, open "
    "the same link again to continue.</p></div>",
)
PAIRS_NOTE = (" Some videos show two agents: then you rate the left and the right agent separately; the "
              "one you rate is shown clearly and the other is greyed out.")

DEMOGRAPHICS_HTML = """<div class="fva-form">
<label>Gender <select name="gender" required><option value="" disabled selected>please choose</option>
<option value="female">Female</option><option value="male">Male</option>
<option value="other">Other / diverse</option><option value="none">Prefer not to say</option></select></label>
<label>Age <input name="age" type="number" min="18" max="120" step="1" required></label></div>"""


@dataclass(frozen=True)
class BundleOptions:
    """The choices a researcher makes for one bundle (``fva study bundle`` options)."""

    title: str | None = None            # None: DEFAULT_TITLE, or SKELETON_TITLE for a gait study
    consent_html: str | None = None
    texts: dict | None = None
    endpoint: str | None = None
    completion_code: str | None = None
    redirect_url: str | None = None
    attention_checks: int = 1           # rating pages (videos) that include the attention statement
    download: str = "always"            # always | fallback (only if the POST did not succeed) | never
    video_width: int | None = None
    randomize_items: bool = False
    jatos: bool = False


def load_texts(path: str | Path) -> dict:
    """Text overrides from a JSON object file; ``StudyError`` naming the key that is not known."""
    p = Path(path)
    doc = load_json(p, error=StudyError, what="texts file")       # the file checked, size-bounded, strict JSON
    if not isinstance(doc, dict):
        raise StudyError("expected a JSON object {key: text}", path=p)
    for k, v in doc.items():
        if k not in TEXT:
            raise StudyError(f"{k}: not a text key (known: {', '.join(TEXT)})", path=p)
        if not isinstance(v, str):
            raise StudyError(f"{k}: expected a string", path=p)
    return doc


def attention_positions(per_participant: int, n_checks: int) -> list[int]:
    """The videos (0-based positions) whose first rating page holds the attention statement:
    ``n_checks`` spread evenly over a participant's ``per_participant`` videos; every video when
    there are as many checks as videos or more (spread over fewer places, two would share one)."""
    n = max(0, min(n_checks, per_participant))
    if n >= per_participant:
        return list(range(per_participant))
    return sorted({min(per_participant - 1, max(0, round((i + 1) * per_participant / (n + 1)) - 1)) for i in range(n)})


def study_title(opts: BundleOptions, kind: str) -> str:
    return opts.title or (SKELETON_TITLE if kind == "skeletons" else DEFAULT_TITLE)


def study_config(stimuli: dict, assignment: dict, opts: BundleOptions, minutes: int, *, kind: str = "",
                 has_pairs: bool = True, storage_key: str = "") -> dict:
    """The ``window.FVA_STUDY`` object the page reads (``stimuli``: id -> what the page needs).

    kind : the set's kind ("skeletons": a gait study's wording). storage_key : names this bundle's
    answers in the browser's localStorage (a different bundle on the same site keeps its own).
    """
    n = assignment["per_participant"]
    skeletons = kind == "skeletons"
    title = study_title(opts, kind)
    text = dict(TEXT, **(SKELETON_TEXT if skeletons else {}), **(opts.texts or {}))
    what = "a walking figure" if skeletons else "animated virtual agents"
    consent = opts.consent_html or DEFAULT_CONSENT.format(title=html.escape(title), n=n, minutes=minutes, what=what)
    subject = "the walking figure" if skeletons else "the agent"
    return {
        "title": title, "consent_html": consent,
        "instructions_pages": [p.format(n=n, subject=subject, pairs=PAIRS_NOTE if has_pairs else "")
                               for p in INSTRUCTIONS],
        "demographics_html": DEMOGRAPHICS_HTML,
        "items": [{"name": k, "prompt": v} for k, v in ITEM_PROMPTS.items()],
        "scale_labels": list(SCALE_LABELS),
        "gender_values": GENDER_VALUES, "csv_columns": list(CSV_COLUMNS), "pid_params": list(PID_PARAMS),
        "stimuli": stimuli, "assignment": assignment, "seed": assignment["seed"], "storage_key": storage_key,
        "endpoint": opts.endpoint, "post_timeout_ms": 15000, "download": opts.download,
        "completion_code": opts.completion_code, "redirect_url": opts.redirect_url, "redirect_delay_ms": 4000,
        "attention_positions": attention_positions(n, opts.attention_checks), "attention_answer": ATTENTION_ANSWER,
        "randomize_items": opts.randomize_items, "video_width": opts.video_width,
        "text": text,
    }
