/* The web study written by `fva study bundle` (jsPsych 8; plain scripts, so it runs from file://).
 *
 * Reads window.FVA_STUDY (study/config.js). Flow: consent, instructions, demographics (gender,
 * age), then this participant's videos, "Video 3 of 6" on every page; each video can be watched
 * again as often as wanted and is followed by the seven friendliness items and the "unnatural"
 * question, once per rated agent (for a pair: left and right separately, in the counterbalanced
 * order of the assignment), with optional attention-check statements among the items; saving (a
 * CSV download in the project's ratings format, and a POST when hosted with an endpoint); the
 * completion code or redirect, shown only once the answers are safe.
 *
 * Every answer is kept in the browser (localStorage) the moment it is given: a reload, a crash or
 * a closed tab resumes at the page the participant was on, with nothing lost or counted twice.
 * Leaving the page mid-study asks first. A failed POST never redirects: the page says so, offers
 * "Try again" and the file, and shows the completion code only after the answers were sent.
 *
 * Which videos: ?pid= (or PROLIFIC_PID / workerId) names a slot of the assignment; an unknown pid
 * gets the spare slot picked by FNV-1a of the pid (the same hash as fva_blender.study.assign), a
 * missing pid a random spare slot (remembered in the browser for a reload); ?slot=N picks slot N.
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

  function rng(seedText) {                     // mulberry32, seeded from the text: the same order on reload
    let a = fnv1a(seedText);
    return () => {
      a = (a + 0x6d2b79f5) >>> 0;
      let t = Math.imul(a ^ (a >>> 15), 1 | a);
      t = (t + Math.imul(t ^ (t >>> 7), 61 | t)) ^ t;
      return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
  }

  function shuffled(list, seedText) {
    const out = list.slice();
    const r = rng(seedText);
    for (let i = out.length - 1; i > 0; i--) {
      const j = Math.floor(r() * (i + 1));
      [out[i], out[j]] = [out[j], out[i]];
    }
    return out;
  }

  // ---------------------------------------------------------------- what is kept in the browser
  const store = {
    get(key) {
      try { return JSON.parse(window.localStorage.getItem(key) || "null"); } catch (e) { return null; }
    },
    set(key, value) {
      try { window.localStorage.setItem(key, JSON.stringify(value)); return true; } catch (e) { return false; }
    },
    drop(key) { try { window.localStorage.removeItem(key); } catch (e) { /* private mode */ } },
  };
  const prefix = `fva-study:${cfg.storage_key}`;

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
    const kept = store.get(`${prefix}:anon`);            // a reload without a pid: the same person
    if (kept && kept.index < a.slots.length) {
      const st = store.get(`${prefix}:${kept.index}:${kept.pid}`);
      if (st && !st.finished) return { pid: kept.pid, index: kept.index, how: "no pid" };
    }
    const rnd = new Uint32Array(2);
    crypto.getRandomValues(rnd);
    const who = { pid: "anon-" + rnd[0].toString(16).padStart(8, "0"),
                  index: spareFrom + (rnd[1] % (a.slots.length - spareFrom)), how: "no pid" };
    store.set(`${prefix}:anon`, { pid: who.pid, index: who.index });
    return who;
  }

  const who = resolveSlot();
  const slot = cfg.assignment.slots[who.index];
  const stateKey = `${prefix}:${who.index}:${who.pid}`;
  const state = store.get(stateKey) || { format: "fva-study-state/1", pid: who.pid, slot: who.index,
                                         records: {}, done: {}, finished: false, saved: null };
  const resumed = Object.keys(state.done).length > 0;
  function keep() { state.kept = store.set(stateKey, state); }
  function record(key, data, step) {
    state.records[key] = Object.assign({}, data, { fva_key: key });
    if (step) state.done[step] = true;
    keep();
  }
  const done = (step) => state.done[step] === true;

  const jsPsych = initJsPsych({ display_element: "fva-study", on_finish: showFinalPage });
  jsPsych.data.addProperties({ participant: who.pid, slot: who.index, slot_how: who.how, resumed });
  const saved = { csv: null, posted: null, post_error: null, downloaded: false, declined: false };
  window.fvaStudy = { jsPsych, who, slot, state, ratingsCsv, saved, stateKey };

  // Leaving mid-study asks first (browsers show their own wording).
  window.addEventListener("beforeunload", (e) => {
    if (done("consent") && !state.finished && !saved.declined) { e.preventDefault(); e.returnValue = ""; }
  });

  function step(id, node) {                      // a page shown only until it is done
    return { timeline: Array.isArray(node) ? node : [node], conditional_function: () => !done(id) };
  }

  const nVideos = slot.trials.length;
  function progress(pos) {
    return `<p class="fva-progress">${T.progress.replace("{n}", pos + 1).replace("{of}", nVideos)}</p>`;
  }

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

  function playsSoFar(pos) {
    return Object.values(state.records).filter((r) => r.fva_role === "video" && r.position === pos + 1).length;
  }

  function videoNode(stim, pos) {
    let playback = {};
    const id = `video:${pos}`;
    return step(id, {
      timeline: [{
        type: jsPsychVideoButtonResponse,
        stimulus: [stim.video],               // the plugin wants an array of sources
        choices: [T.replay, T.continue],
        prompt: `<p class="fva-prompt">${stim.pair ? T.video_prompt_pair : T.video_prompt}</p>`,
        width: cfg.video_width,
        autoplay: true,
        controls: false,
        response_allowed_while_playing: false, // watch once to the end; then replay or go on
        data: { fva_role: "video", fva_step: id, stimulus_id: stim.id, position: pos + 1 },
        on_load: () => {
          playback = {};
          const el = jsPsych.getDisplayElement();
          el.insertAdjacentHTML("afterbegin", progress(pos));
          watchVideo(stim, playback);
        },
        on_finish: (d) => {
          d.play = playsSoFar(pos) + 1;
          Object.assign(d, playback);
          record(`${id}:play${d.play}`, d, d.response === 1 ? id : null);
        },
      }],
      loop_function: (data) => data.values()[0].response === 0,
    });
  }

  // ---------------------------------------------------------------- rating pages
  function capital(s) { return s.charAt(0).toUpperCase() + s.slice(1); }

  function scaleHead() {
    return `<div class="fva-scale-head" aria-hidden="true"><span></span>${cfg.scale_labels
      .map((l) => `<span>${l}</span>`).join("")}</div>`;
  }

  function itemRow(name, prompt) {
    const opts = cfg.scale_labels.map((label, i) =>
      `<label class="fva-opt"><input type="radio" name="${name}" value="${i + 1}" required>` +
      `<span class="fva-opt-text">${label}</span></label>`).join("");
    return `<div class="fva-item" role="radiogroup" aria-labelledby="fva-q-${name}" data-name="${name}">` +
           `<div class="fva-statement" id="fva-q-${name}">${prompt}</div>${opts}</div>`;
  }

  function posterHtml(stim, agent) {
    if (!stim.poster) return "";
    const dim = !stim.pair ? "" : `<div class="fva-dim fva-dim-${agent.side === "left" ? "right" : "left"}"></div>`;
    return `<div class="fva-poster-wrap"><img class="fva-poster" src="${stim.poster}" alt="">${dim}</div>`;
  }

  function ratingNode(stim, agent, pos, nth, of, attention) {
    const id = `rate:${pos}:${nth}`;
    const subject = stim.pair ? T.subject_pair.replace("{side}", T["side_" + agent.side] || agent.side) : T.subject_single;
    const which = stim.pair ? T.rate_pair.replace("{side}", T["side_" + agent.side] || agent.side)
                                       .replace("{n}", nth).replace("{of}", of) : T.rate_single;
    let items = cfg.items.map((it) => ({ name: it.name, prompt: it.prompt.replace("{Agent}", capital(subject))
                                                                          .replace("{agent}", subject) }));
    if (cfg.randomize_items) items = shuffled(items, `${cfg.seed}:${who.pid}:${id}`);
    if (attention) {
      const at = Math.floor(rng(`${cfg.seed}:${who.pid}:${id}:attention`)() * (items.length - 1)) + 1;
      items.splice(at, 0, { name: "attention", prompt: T.attention_prompt.replace("{label}",
                                                                          cfg.scale_labels[cfg.attention_answer - 1]) });
    }
    const form = `<div class="fva-rating"><div class="fva-rate-media">${posterHtml(stim, agent)}</div>` +
                 `<div class="fva-rate-form">${progress(pos)}<p class="fva-prompt">${which}</p>` +
                 `<div class="fva-scale">${scaleHead()}${items.map((it) => itemRow(it.name, it.prompt)).join("")}` +
                 `</div></div></div>`;
    return step(id, {
      type: jsPsychSurveyHtmlForm,
      html: form,
      button_label: T.next,
      data: { fva_role: "rating", fva_step: id, stimulus_id: stim.id, rating_id: agent.rating_id, side: agent.side,
              rating_position: nth, position: pos + 1, item_order: items.map((it) => it.name).join(" ") },
      on_load: () => {
        const el = jsPsych.getDisplayElement();
        el.classList.add("fva-wide");
        el.querySelectorAll(".fva-item").forEach((row) => row.addEventListener("change", () => row.classList.add("fva-answered")));
      },
      on_finish: (d) => {
        jsPsych.getDisplayElement().classList.remove("fva-wide");
        const answers = {};
        for (const [k, v] of Object.entries(d.response)) answers[k] = Number(v);
        d.response = answers;
        if (attention) d.attention_passed = answers.attention === cfg.attention_answer;
        record(id, d, id);
      },
    });
  }

  function ratingOrder(stim, firstSide) {
    if (!stim.pair) return stim.agents;
    const first = stim.agents.filter((a) => a.side === firstSide);
    return first.concat(stim.agents.filter((a) => a.side !== firstSide));
  }

  // ---------------------------------------------------------------- the ratings CSV
  function csvCell(v) {
    const s = v === null || v === undefined ? "" : String(v);
    return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
  }

  function ratingsCsv() {
    const recs = Object.values(state.records);
    const demo = state.records.demographics;
    const answers = demo ? demo.response : {};
    const gender = cfg.gender_values[answers.gender] !== undefined ? cfg.gender_values[answers.gender] : "";
    const plays = {};
    for (const v of recs.filter((r) => r.fva_role === "video")) plays[v.stimulus_id] = Math.max(plays[v.stimulus_id] || 0, v.play);
    const rated = recs.filter((r) => r.fva_role === "rating")
      .sort((a, b) => a.position - b.position || a.rating_position - b.rating_position);
    const checks = rated.filter((r) => r.attention_passed !== undefined);
    const attention = checks.length ? (checks.every((c) => c.attention_passed) ? "passed" : "failed") : "";
    const lines = [cfg.csv_columns.join(",")];
    for (const t of rated) {
      for (const it of cfg.items) {
        const r = t.response[it.name];
        if (!(r >= 1 && r <= cfg.scale_labels.length)) continue;
        const row = [who.pid, gender, t.rating_id, it.name, r, answers.age || "", t.stimulus_id, t.side,
                     t.rating_position, plays[t.stimulus_id] || 0, attention, who.index, t.rt];
        lines.push(row.map(csvCell).join(","));
      }
    }
    return lines.join("\n") + "\n";
  }

  function fileName() {
    const stamp = (state.started || new Date().toISOString()).replace(/[:.]/g, "-");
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
                                  ratings_csv: csv, jspsych_data: Object.values(state.records) });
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

  const online = () => Boolean(cfg.endpoint && !isFile) || Boolean(window.jatos && window.jatos.submitResultData);

  async function send() {
    saved.csv = ratingsCsv();
    saved.post_error = null;
    let ok = true;
    if (cfg.endpoint && !isFile) {
      try { await post(saved.csv); } catch (e) { ok = false; saved.post_error = String(e); }
    }
    if (window.jatos && window.jatos.submitResultData) {
      try { await window.jatos.submitResultData(saved.csv); } catch (e) { ok = false; saved.post_error = String(e); }
    }
    saved.posted = online() ? ok : null;
    return ok;
  }

  async function saveAll() {
    const ok = await send();
    if (cfg.download === "always" || (cfg.download === "fallback" && !ok) || (!online() && cfg.download !== "never")) {
      download(saved.csv, fileName());
      saved.downloaded = true;
    }
    state.saved = { posted: saved.posted, downloaded: saved.downloaded, post_error: saved.post_error };
    state.finished = ok;                        // answers safe: sent, or (offline) in the file
    keep();
    return state.saved;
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
    const el = jsPsych.getDisplayElement() || document.getElementById("fva-study");
    el.classList.remove("fva-wide");
    if (state.saved) Object.assign(saved, state.saved, { csv: saved.csv || ratingsCsv() });
    const parts = [`<div class="fva-final"><h2>${T.thanks}</h2>`];
    if (!state.finished) {                      // the POST failed: no code, no redirect (Prolific)
      parts.push(`<p class="fva-warning" id="fva-unsent">${T.post_failed}</p>`,
                 `<p><button class="jspsych-btn" id="fva-retry">${T.retry}</button></p>`,
                 `<p>${T.post_failed_file}</p>`);
    } else {
      const { code, redirect } = completion();
      if (code) parts.push(`<p>${T.code_is}</p><p class="fva-code" id="fva-code">${code}</p>`);
      if (saved.posted === true) parts.push(`<p>${T.saved_online}</p>`);
      if (saved.downloaded) parts.push(`<p>${T.saved_download.replace("{file}", fileName())}</p>`);
      if (saved.posted !== true && !isFile && !online()) parts.push(`<p class="fva-warning">${T.send_file}</p>`);
      if (redirect) {
        parts.push(`<p>${T.redirecting} <a href="${redirect}">${T.redirect_link}</a></p>`);
        setTimeout(() => { window.location.href = redirect; }, cfg.redirect_delay_ms);
      }
    }
    parts.push(`<p><button class="jspsych-btn" id="fva-download">${T.download_again}</button></p>`);
    el.innerHTML = parts.join("") + "</div>";
    document.getElementById("fva-download").addEventListener("click", () => download(saved.csv || ratingsCsv(), fileName()));
    const retry = document.getElementById("fva-retry");
    if (retry) {
      retry.addEventListener("click", async () => {
        retry.disabled = true;
        retry.textContent = T.retrying;
        const ok = await send();
        state.saved = Object.assign({}, state.saved, { posted: saved.posted, post_error: saved.post_error });
        state.finished = ok;
        keep();
        showFinalPage();
      });
    }
  }

  // ---------------------------------------------------------------- the timeline
  if (!state.started) { state.started = new Date().toISOString(); keep(); }
  const timeline = [];
  if (resumed && !state.finished) {
    timeline.push({ type: jsPsychHtmlButtonResponse, stimulus: `<div class="fva-consent"><p>${T.resumed}</p></div>`,
                    choices: [T.resume], data: { fva_role: "resume" } });
  }
  timeline.push(step("consent", {
    type: jsPsychHtmlButtonResponse,
    stimulus: cfg.consent_html,
    choices: [T.agree, T.decline],
    data: { fva_role: "consent", fva_step: "consent" },
    on_finish: (d) => {
      if (d.response !== 0) {
        saved.declined = true;
        store.drop(stateKey);
        jsPsych.abortExperiment(T.declined);
      } else {
        record("consent", d, "consent");
      }
    },
  }), step("instructions", {
    type: jsPsychInstructions,
    pages: cfg.instructions_pages,
    show_clickable_nav: true,
    button_label_next: T.next,
    button_label_previous: T.previous,
    data: { fva_role: "instructions", fva_step: "instructions" },
    on_finish: (d) => record("instructions", d, "instructions"),
  }), step("demographics", {
    type: jsPsychSurveyHtmlForm,
    preamble: `<p class="fva-prompt">${T.demographics}</p>`,
    html: cfg.demographics_html,
    button_label: T.next,
    data: { fva_role: "demographics", fva_step: "demographics" },
    on_finish: (d) => record("demographics", d, "demographics"),
  }));
  const todo = slot.trials.map((t, pos) => ({ stim: cfg.stimuli[t.stimulus], pos }))
    .filter(({ pos }) => !done(`video:${pos}`));
  // Chrome refuses fetch() on file:// pages, and the preload plugin fetches videos; images load fine.
  timeline.push({ type: jsPsychPreload, images: slot.trials.map((t) => cfg.stimuli[t.stimulus].poster).filter(Boolean),
                  video: isFile ? [] : todo.map(({ stim }) => stim.video), message: T.loading,
                  continue_after_error: true, data: { fva_role: "preload" } });
  const checks = new Set(cfg.attention_positions.filter((p) => p < nVideos));
  slot.trials.forEach((t, pos) => {
    const stim = cfg.stimuli[t.stimulus];
    timeline.push(videoNode(stim, pos));
    const order = ratingOrder(stim, t.first_side);
    order.forEach((agent, i) => timeline.push(ratingNode(stim, agent, pos, i + 1, order.length,
                                                         checks.has(pos) && i === 0)));
  });
  timeline.push({ type: jsPsychCallFunction, async: true, data: { fva_role: "save" },
                  func: (finish) => { saveAll().then(finish, (e) => finish({ error: String(e) })); } });
  const start = () => {
    if (state.finished) {                       // came back after the end: the final page again
      jsPsych.run([{ type: jsPsychCallFunction, func: () => {}, data: { fva_role: "final" } }]);
    } else {
      jsPsych.run(timeline);
    }
  };
  // On JATOS (bundle --jatos adds jatos.js) start once its API is ready; anywhere else at once.
  if (window.jatos && window.jatos.onLoad) window.jatos.onLoad(start);
  else start();
})();
