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
    "thanks": "Thank you for taking part!", "code_is": "Your completion code:",
    "saved_online": "Your answers have been sent.",
    "post_failed": "Your answers could not be sent. They were saved as a file in your downloads; please send it to the researchers.",
    "saved_download": "Your answers were saved as a CSV file in your downloads.",
    "download_again": "Save my answers again",
    "redirecting": "You will be taken back in a few seconds.", "redirect_link": "Continue now",
}

DEFAULT_CONSENT = """<div class="fva-consent"><h2>{title}</h2>
<p>In this study you will watch {n} short videos of animated virtual agents and say how you see them.
It takes about {minutes} minutes. There are no right or wrong answers.</p>
<p>Taking part is voluntary; you can stop at any time by closing the page. We record your answers,
your age and gender, and no other personal information. The answers are used for research only.</p>
<p><i>Researchers: replace this text with your approved consent form (<code>fva study bundle --consent FILE.html</code>).</i></p>
<p>Do you agree to take part?</p></div>"""

INSTRUCTIONS = (
    "<div class='fva-consent'><h3>What you will do</h3><p>You will see {n} videos, one after another. "
    "Each video plays once by itself; press <b>Watch again</b> as often as you like, then "
    "<b>Continue to the questions</b>.</p><p>After each video you say how much you agree with a few "
    "statements about the agent, from <i>Strongly disagree</i> to <i>Strongly agree</i>. Some videos show "
    "two agents: then you rate the left and the right agent separately; the one you rate is shown clearly "
    "and the other is greyed out.</p></div>",
)

DEMOGRAPHICS_HTML = """<div class="fva-form">
<label>Gender <select name="gender" required><option value="" disabled selected>please choose</option>
<option value="female">Female</option><option value="male">Male</option>
<option value="other">Other / diverse</option><option value="none">Prefer not to say</option></select></label>
<label>Age <input name="age" type="number" min="18" max="120" step="1" required></label></div>"""


@dataclass(frozen=True)
class BundleOptions:
    """The choices a researcher makes for one bundle (``fva study bundle`` options)."""

    title: str = "How do these virtual agents come across?"
    consent_html: str | None = None
    texts: dict | None = None
    endpoint: str | None = None
    completion_code: str | None = None
    redirect_url: str | None = None
    attention_check: bool = True
    download: str = "always"            # always | fallback (only if the POST did not succeed) | never
    video_width: int | None = None
    randomize_items: bool = False
    jatos: bool = False


def load_texts(path: str | Path) -> dict:
    """Text overrides from a JSON object file; ``StudyError`` naming the key that is not known."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"cannot read texts: {exc}", path=p) from None
    except json.JSONDecodeError as exc:
        raise StudyError(f"column {exc.colno}: not valid JSON: {exc.msg}", path=p, line=exc.lineno) from None
    if not isinstance(doc, dict):
        raise StudyError("expected a JSON object {key: text}", path=p)
    for k, v in doc.items():
        if k not in TEXT:
            raise StudyError(f"{k}: not a text key (known: {', '.join(TEXT)})", path=p)
        if not isinstance(v, str):
            raise StudyError(f"{k}: expected a string", path=p)
    return doc


def study_config(stimuli: dict, assignment: dict, opts: BundleOptions, minutes: int) -> dict:
    """The ``window.FVA_STUDY`` object the page reads (``stimuli``: id -> what the page needs)."""
    n = assignment["per_participant"]
    consent = opts.consent_html or DEFAULT_CONSENT.format(title=html.escape(opts.title), n=n, minutes=minutes)
    return {
        "title": opts.title, "consent_html": consent,
        "instructions_pages": [p.format(n=n) for p in INSTRUCTIONS],
        "demographics_html": DEMOGRAPHICS_HTML,
        "items": [{"name": k, "prompt": v} for k, v in ITEM_PROMPTS.items()],
        "scale_labels": list(SCALE_LABELS), "scale_width": None,
        "gender_values": GENDER_VALUES, "csv_columns": list(CSV_COLUMNS), "pid_params": list(PID_PARAMS),
        "stimuli": stimuli, "assignment": assignment,
        "endpoint": opts.endpoint, "post_timeout_ms": 15000, "download": opts.download,
        "completion_code": opts.completion_code, "redirect_url": opts.redirect_url, "redirect_delay_ms": 4000,
        "attention_check": opts.attention_check, "attention_answer": 2,
        "randomize_items": opts.randomize_items, "video_width": opts.video_width,
        "text": dict(TEXT, **(opts.texts or {})),
    }
