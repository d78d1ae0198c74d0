// alpromp session serve: the page's little script. Every action goes to the server (which
// calls the same Session API as the CLI); the page then re-reads the server-rendered parts.
// It also polls /api/version, so changes made meanwhile with `alpromp session ...` show up.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const pollMs = Number(document.body.dataset.pollMs) || 2000;
  let version = document.body.dataset.version;
  let refreshing = Promise.resolve();

  function show(kind, text) {
    $("banner").className = "banner " + kind;
    $("message").textContent = text;
    $("banner").hidden = false;
    // the banner sits above the page (it covers nothing): bring it into view if scrolled away
    $("banner").scrollIntoView({ block: "nearest" });
  }
  $("dismiss").addEventListener("click", () => { $("banner").hidden = true; });

  async function answer(res) {
    try {
      return await res.json();
    } catch (e) {
      return { error: `the server answered ${res.status} ${res.statusText}` };
    }
  }

  // POST a form to the server; shows its message and redraws. Returns the answer or null.
  async function act(url, body, button) {
    if (button) button.disabled = true;
    try {
      const res = await fetch(url, {
        method: "POST", body, credentials: "same-origin", headers: { "X-Alpromp-Request": "1" },
      });
      const data = await answer(res);
      if (!res.ok || data.error) {
        show("error", data.error || `the server answered ${res.status}`);
        return null;
      }
      show("ok", data.message);
      return data;
    } catch (e) {
      show("error", "the server cannot be reached (is `alpromp session serve` still running?)");
      return null;
    } finally {
      if (button) button.disabled = false;
      await refresh();
    }
  }

  function setLive(ok) {
    const live = $("live");
    live.classList.toggle("offline", !ok);
    live.textContent = ok ? "live" : "server unreachable";
  }

  function loadMap(v) {
    for (const [id, path] of [["map", "/map.png"], ["success-map", "/success.png"]]) {
      const img = $(id);
      const next = new Image();  // swap only when loaded: no flicker
      next.onload = () => { img.src = next.src; img.dataset.version = String(v); };
      next.src = path + "?v=" + encodeURIComponent(v);
    }
  }

  async function doRefresh() {
    const res = await fetch("/api/parts", { cache: "no-store", credentials: "same-origin" });
    const parts = await answer(res);
    if (!res.ok || parts.error) {
      show("error", parts.error || `the server answered ${res.status}`);
      return;
    }
    for (const id of ["status", "pending", "history"]) $(id).innerHTML = parts[id];
    for (const [id, key] of [["map-warning", "map_warning"], ["success-warning", "success_warning"]]) {
      const warning = $(id);
      warning.hidden = !parts[key];
      warning.textContent = parts[key] || "";
    }
    version = String(parts.version);
    document.body.dataset.version = version;
    loadMap(version);
  }

  function refresh() {  // one after the other, each reading the server afresh
    refreshing = refreshing.then(doRefresh).catch(() => setLive(false));
    return refreshing;
  }

  async function poll() {
    try {
      const res = await fetch("/api/version", { cache: "no-store", credentials: "same-origin" });
      const data = await answer(res);
      setLive(res.ok);
      if (res.ok && String(data.version) !== version) await refresh();
    } catch (e) {
      setLive(false);
    } finally {
      setTimeout(poll, pollMs);
    }
  }

  function onSubmit(id, handler) {
    $(id).addEventListener("submit", (ev) => {
      ev.preventDefault();
      handler(ev.target, ev.submitter || ev.target.querySelector("button[type=submit]"));
    });
  }

  onSubmit("propose-form", (form, button) => act("/api/next", new FormData(form), button));

  onSubmit("upload-form", async (form, button) => {
    const data = await act("/api/add", new FormData(form), button);
    if (data) {
      $("file").value = "";
      for (const input of form.querySelectorAll("[data-dim]")) input.value = "";
    }
  });

  onSubmit("practice-form", (form, button) => {
    const body = new FormData(form);
    body.set("outcome", button.value);  // which button: Succeeded or Failed
    return act("/api/practice", body, button);
  });

  onSubmit("plan-form", async (form, button) => {
    $("plan-result").hidden = true;
    const data = await act("/api/plan", new FormData(form), button);
    if (data) {
      $("plan-summary").textContent = data.message;
      $("download").href = data.download;
      $("plan-result").hidden = false;
    }
  });

  $("pending").addEventListener("click", async (ev) => {
    const button = ev.target.closest("button");
    if (!button) return;
    const context = button.dataset.context;
    if (button.classList.contains("use-context")) {
      // the exact pose ("x,y,yaw" for the planar type; angles in radians) into the upload
      // form's fields, one per dimension, the angles in degrees
      const values = context.split(",").map(Number);
      const inputs = $("upload-form").querySelectorAll("[data-dim]");
      inputs.forEach((input, i) => {
        const v = values[i];
        input.value = input.dataset.unit === "deg" ? String(parseFloat((v * 180 / Math.PI).toFixed(9))) : String(v);
      });
      inputs[0].closest("details").open = true;
      $("file").focus();
    } else if (button.classList.contains("mark-infeasible")) {
      if (!window.confirm(`Mark ${button.dataset.label} infeasible? This is logged; the history's Retract button takes it back.`)) return;
      const body = new FormData();
      body.set("context", context);
      await act("/api/infeasible", body, button);
    }
  });

  $("history").addEventListener("click", async (ev) => {
    const button = ev.target.closest("button.retract");
    if (!button) return;
    const event = button.dataset.event;
    if (!window.confirm(`Take back event ${event}? A retraction is logged and the library is rebuilt without it.`)) return;
    const body = new FormData();
    body.set("event", event);
    await act("/api/retract", body, button);
  });

  $("map").dataset.version = version;
  $("success-map").dataset.version = version;
  setTimeout(poll, pollMs);
})();
