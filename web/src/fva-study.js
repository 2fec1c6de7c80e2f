/* The web study written by `fva study bundle` (jsPsych 8; plain scripts, so it runs from file://).
 *
 * Reads window.FVA_STUDY (study/config.js). Flow: consent, instructions, demographics (gender,
 * age), then this participant's videos; each video can be watched again as often as wanted and is
 * followed by the seven friendliness items and the "unnatural" question, once per rated agent (for
 * a pair: left and right separately, in the counterbalanced order of the assignment); an optional
 * attention check; saving (a CSV download in the project's ratings format, and a POST when hosted
 * and an endpoint is configured); the completion code or redirect.
 *
 * Which videos: ?pid= (or PROLIFIC_PID / workerId) names a slot of the assignment; an unknown pid
 * gets the spare slot picked by FNV-1a of the pid (the same hash as fva_blender.study.assign), a
 * missing pid a random spare slot; ?slot=N picks slot N directly.
 */
(function () {
  "use strict";
  const cfg = window.FVA_STUDY;
  const params = new URLSearchParams(window.location.search);
  const isFile = window.location.protocol === "file:";
  const T = cfg.text;

  function fnv1a(text) {
    let h = 0x811c9dc5;
    for (const b of new TextEncoder().encode(text)) h = Math.imul(h ^ b, 0x01000193) >>> 0;
    return h >>> 0;
  }

  function resolveSlot() {
    const a = cfg.assignment;
    let pid = null;
    for (const key of cfg.pid_params) {
      const v = params.get(key);
      if (v && v.trim()) { pid = v.trim(); break; }
    }
    const spareFrom = a.slots.length > a.named ? a.named : 0;
    const slotParam = params.get("slot");
    if (slotParam !== null && /^\d+$/.test(slotParam) && Number(slotParam) < a.slots.length) {
      const i = Number(slotParam);
      return { pid: pid || a.slots[i].pid, index: i, how: "slot parameter" };
    }
    if (pid !== null) {
      const own = a.slots.slice(0, a.named).findIndex((s) => s.pid === pid);
      if (own >= 0) return { pid, index: own, how: "listed pid" };
      return { pid, index: spareFrom + (fnv1a(pid) % (a.slots.length - spareFrom)), how: "unknown pid" };
    }
    const rnd = new Uint32Array(2);
    crypto.getRandomValues(rnd);
    return { pid: "anon-" + rnd[0].toString(16).padStart(8, "0"),
             index: spareFrom + (rnd[1] % (a.slots.length - spareFrom)), how: "no pid" };
  }

  const who = resolveSlot();
  const slot = cfg.assignment.slots[who.index];
  const jsPsych = initJsPsych({ display_element: "fva-study", on_finish: showFinalPage });
  jsPsych.data.addProperties({ participant: who.pid, slot: who.index, slot_how: who.how });
  const saved = { csv: null, posted: null, post_error: null, downloaded: false, declined: false };
  window.fvaStudy = { jsPsych, who, slot, ratingsCsv, saved };

  // ---------------------------------------------------------------- video trials
  function watchVideo(stim, playback) {
    const video = document.getElementById("jspsych-video-button-response-stimulus");
    if (!video) return;
    video.playsInline = true;                  // iOS Safari: play in the page, not full screen
    video.setAttribute("playsinline", "");
    if (stim.poster) video.poster = stim.poster;
    video.addEventListener("loadedmetadata", () => {
      playback.video_width = video.videoWidth;
      playback.video_height = video.videoHeight;
    });
    video.addEventListener("timeupdate", () => {
      playback.max_time = Math.max(playback.max_time || 0, video.currentTime);
    });
    video.addEventListener("ended", () => {
      const q = video.getVideoPlaybackQuality ? video.getVideoPlaybackQuality() : null;
      playback.frames_decoded = q ? q.totalVideoFrames : null;
      playback.ended = true;
    });
    const sources = video.querySelectorAll("source");
    const last = sources.length ? sources[sources.length - 1] : video;
    last.addEventListener("error", () => {
      playback.error = true;
      const box = document.getElementById("jspsych-video-button-response-btngroup");
      if (box) {
        box.insertAdjacentHTML("beforebegin", `<p class="fva-warning">${T.video_error}</p>`);
        for (const b of box.children) b.removeAttribute("disabled");
      }
    });
    // Autoplay with sound needs an earlier user gesture (the consent click); if the browser still
    // refuses, play muted (the videos are silent), and as a last resort show a play button.
    const p = video.play();
    if (p && p.catch) {
      p.catch(() => {
        video.muted = true;
        video.play().catch(() => {
          video.controls = true;
          video.insertAdjacentHTML("afterend", `<p class="fva-warning">${T.tap_to_play}</p>`);
        });
      });
    }
  }

  function videoNode(stim, position) {
    let plays = 0;
    let playback = {};
    return {
      timeline: [{
        type: jsPsychVideoButtonResponse,
        stimulus: [stim.video],               // the plugin wants an array of sources
        choices: [T.replay, T.continue],
        prompt: `<p class="fva-prompt">${stim.pair ? T.video_prompt_pair : T.video_prompt}</p>`,
        width: cfg.video_width,
        autoplay: true,
        controls: false,
        response_allowed_while_playing: false, // watch once to the end; then replay or go on
        data: { fva_role: "video", stimulus_id: stim.id, position: position + 1 },
        on_load: () => { playback = {}; watchVideo(stim, playback); },
        on_finish: (d) => { plays += 1; d.play = plays; Object.assign(d, playback); },
      }],
      loop_function: (data) => data.values()[0].response === 0,
    };
  }

  // ---------------------------------------------------------------- rating trials
  function preamble(stim, agent, nth, of) {
    const dim = !stim.pair ? "" : `<div class="fva-dim fva-dim-${agent.side === "left" ? "right" : "left"}"></div>`;
    const img = stim.poster ? `<div class="fva-poster-wrap"><img class="fva-poster" src="${stim.poster}" alt="">${dim}</div>` : "";
    const which = stim.pair ? T.rate_pair.replace("{side}", T["side_" + agent.side] || agent.side)
                                       .replace("{n}", nth).replace("{of}", of) : T.rate_single;
    return `${img}<p class="fva-prompt">${which}</p>`;
  }

  function capital(s) { return s.charAt(0).toUpperCase() + s.slice(1); }

  function ratingTrial(stim, agent, nth, of) {
    const subject = stim.pair ? T.subject_pair.replace("{side}", T["side_" + agent.side] || agent.side) : T.subject_single;
    return {
      type: jsPsychSurveyLikert,
      preamble: preamble(stim, agent, nth, of),
      questions: cfg.items.map((it) => ({ prompt: it.prompt.replace("{Agent}", capital(subject))
                                                           .replace("{agent}", subject), name: it.name,
                                          labels: cfg.scale_labels, required: true })),
      randomize_question_order: cfg.randomize_items,
      scale_width: cfg.scale_width,
      button_label: T.next,
      data: { fva_role: "rating", stimulus_id: stim.id, rating_id: agent.rating_id, side: agent.side,
              rating_position: nth },
    };
  }

  function ratingOrder(stim, firstSide) {
    if (!stim.pair) return stim.agents;
    const first = stim.agents.filter((a) => a.side === firstSide);
    return first.concat(stim.agents.filter((a) => a.side !== firstSide));
  }

  function attentionTrial() {
    return {
      type: jsPsychSurveyLikert,
      questions: [{ prompt: T.attention_prompt.replace("{label}", cfg.scale_labels[cfg.attention_answer]),
                    name: "attention", labels: cfg.scale_labels, required: true }],
      scale_width: cfg.scale_width,
      button_label: T.next,
      data: { fva_role: "attention" },
      on_finish: (d) => { d.passed = d.response.attention === cfg.attention_answer; },
    };
  }

  // ---------------------------------------------------------------- the ratings CSV
  function csvCell(v) {
    const s = v === null || v === undefined ? "" : String(v);
    return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
  }

  function ratingsCsv() {
    const data = jsPsych.data.get();
    const demo = data.filter({ fva_role: "demographics" }).values()[0];
    const answers = demo ? demo.response : {};
    const gender = cfg.gender_values[answers.gender] !== undefined ? cfg.gender_values[answers.gender] : "";
    const plays = {};
    for (const v of data.filter({ fva_role: "video" }).values()) plays[v.stimulus_id] = v.play;
    const checks = data.filter({ fva_role: "attention" }).values();
    const attention = checks.length ? (checks.every((c) => c.passed) ? "passed" : "failed") : "";
    const lines = [cfg.csv_columns.join(",")];
    for (const t of data.filter({ fva_role: "rating" }).values()) {
      for (const it of cfg.items) {
        const r = t.response[it.name];
        if (r === undefined || r === null || r === "") continue;
        const row = [who.pid, gender, t.rating_id, it.name, r + 1, answers.age || "", t.stimulus_id, t.side,
                     t.rating_position, plays[t.stimulus_id] || 0, attention, who.index, t.rt];
        lines.push(row.map(csvCell).join(","));
      }
    }
    return lines.join("\n") + "\n";
  }

  function fileName() {
    const stamp = new Date().toISOString().replace(/[:.]/g, "-");
    return `fva-ratings-${who.pid.replace(/[^A-Za-z0-9_.-]/g, "_")}-${stamp}.csv`;
  }

  function download(text, name) {
    const url = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
    const a = document.createElement("a");
    a.href = url;
    a.download = name;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(url); a.remove(); }, 2000);
  }

  async function post(csv) {
    const body = JSON.stringify({ format: "fva-study-result/1", participant: who.pid, slot: who.index,
                                  ratings_csv: csv, jspsych_data: jsPsych.data.get().values() });
    const ctl = new AbortController();
    const timer = setTimeout(() => ctl.abort(), cfg.post_timeout_ms);
    try {
      // text/plain keeps the request "simple" (no CORS preflight); the body is JSON.
      const res = await fetch(cfg.endpoint, { method: "POST", body, signal: ctl.signal,
                                              headers: { "Content-Type": "text/plain;charset=UTF-8" } });
      if (!res.ok) throw new Error(`HTTP ${res.status}`);
      return true;
    } finally {
      clearTimeout(timer);
    }
  }

  async function saveAll() {
    saved.csv = ratingsCsv();
    if (cfg.endpoint && !isFile) {
      try { saved.posted = await post(saved.csv); } catch (e) { saved.posted = false; saved.post_error = String(e); }
    }
    if (window.jatos && window.jatos.submitResultData) {
      try { await window.jatos.submitResultData(saved.csv); } catch (e) { saved.post_error = String(e); }
    }
    if (cfg.download === "always" || (cfg.download === "fallback" && saved.posted !== true)) {
      download(saved.csv, fileName());
      saved.downloaded = true;
    }
    return { posted: saved.posted, post_error: saved.post_error, downloaded: saved.downloaded };
  }

  // ---------------------------------------------------------------- the end
  function completion() {
    const code = params.get("cc") || cfg.completion_code || "";
    let redirect = params.get("redirect") || cfg.redirect_url || "";
    if (redirect && !/^https?:\/\//i.test(redirect)) redirect = "";
    redirect = redirect.replace("{cc}", encodeURIComponent(code)).replace("{pid}", encodeURIComponent(who.pid));
    return { code, redirect };
  }

  function showFinalPage() {
    if (saved.declined) return;                 // no code, no redirect, nothing saved: jsPsych shows T.declined
    const { code, redirect } = completion();
    const el = jsPsych.getDisplayElement();
    const parts = [`<div class="fva-final"><h2>${T.thanks}</h2>`];
    if (code) parts.push(`<p>${T.code_is}</p><p class="fva-code" id="fva-code">${code}</p>`);
    if (saved.posted === true) parts.push(`<p>${T.saved_online}</p>`);
    if (saved.posted === false) parts.push(`<p class="fva-warning">${T.post_failed}</p>`);
    if (saved.downloaded) parts.push(`<p>${T.saved_download}</p>`);
    parts.push(`<p><button class="jspsych-btn" id="fva-download">${T.download_again}</button></p>`);
    if (redirect) parts.push(`<p>${T.redirecting} <a href="${redirect}">${T.redirect_link}</a></p>`);
    el.innerHTML = parts.join("") + "</div>";
    document.getElementById("fva-download").addEventListener("click", () => download(saved.csv || ratingsCsv(), fileName()));
    if (redirect) setTimeout(() => { window.location.href = redirect; }, cfg.redirect_delay_ms);
  }

  // ---------------------------------------------------------------- the timeline
  const timeline = [{
    type: jsPsychHtmlButtonResponse,
    stimulus: cfg.consent_html,
    choices: [T.agree, T.decline],
    data: { fva_role: "consent" },
    on_finish: (d) => { if (d.response !== 0) { saved.declined = true; jsPsych.abortExperiment(T.declined); } },
  }, {
    type: jsPsychInstructions,
    pages: cfg.instructions_pages,
    show_clickable_nav: true,
    button_label_next: T.next,
    button_label_previous: T.previous,
    data: { fva_role: "instructions" },
  }, {
    type: jsPsychSurveyHtmlForm,
    preamble: `<p class="fva-prompt">${T.demographics}</p>`,
    html: cfg.demographics_html,
    button_label: T.next,
    data: { fva_role: "demographics" },
  }];
  const stimuli = slot.trials.map((t) => cfg.stimuli[t.stimulus]);
  // Chrome refuses fetch() on file:// pages, and the preload plugin fetches videos; images load fine.
  timeline.push({ type: jsPsychPreload, images: stimuli.map((s) => s.poster).filter(Boolean),
                  video: isFile ? [] : stimuli.map((s) => s.video), message: T.loading,
                  continue_after_error: true, data: { fva_role: "preload" } });
  const attentionAfter = Math.floor((slot.trials.length - 1) / 2);
  slot.trials.forEach((t, pos) => {
    const stim = cfg.stimuli[t.stimulus];
    timeline.push(videoNode(stim, pos));
    const order = ratingOrder(stim, t.first_side);
    order.forEach((agent, i) => timeline.push(ratingTrial(stim, agent, i + 1, order.length)));
    if (cfg.attention_check && pos === attentionAfter) timeline.push(attentionTrial());
  });
  timeline.push({ type: jsPsychCallFunction, async: true, data: { fva_role: "save" },
                  func: (done) => { saveAll().then(done, (e) => done({ error: String(e) })); } });
  // On JATOS (bundle --jatos adds jatos.js) start once its API is ready; anywhere else at once.
  if (window.jatos && window.jatos.onLoad) window.jatos.onLoad(() => jsPsych.run(timeline));
  else jsPsych.run(timeline);
})();
