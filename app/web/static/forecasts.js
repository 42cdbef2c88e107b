/* wheelpoly dashboard, forecast parts (separate from dashboard.js on purpose):
 * - fleet page: a "Due" column (recommended re-profiling km and date, from
 *   /api/v1/fleet/reprofiling-plan) added to every row dashboard.js renders; sortable;
 * - plan page (/dashboard/plan): the re-profiling plan as a table sorted by date, CSV download;
 * - wheel page: the forecast figure (measured points, predicted levels with the band, limits,
 *   recommended mileage) from /api/v1/wheels/{key}/forecast/figures/trajectory.
 * Requests carry the dashboard's HttpOnly session cookie (same origin), as dashboard.js does.
 */
(function () {
  "use strict";

  var API = "/api/v1";
  var POLL_MS = 10000;

  function $(id) { return document.getElementById(id); }
  function get(path, accept) {
    var h = { "Accept": accept || "application/json" };
    return fetch(path, { headers: h, cache: "no-store", credentials: "same-origin" })
      .then(function (r) {
        if (r.status === 401) {
          window.location.assign("/dashboard/login?next=" + encodeURIComponent(window.location.pathname));
        }
        if (!r.ok) throw new Error("HTTP " + r.status);
        return accept === "text/csv" ? r.text() : r.json();
      });
  }
  function km(v) { return v == null ? "" : Math.round(v).toLocaleString("en") + " km"; }
  function td(text) { var c = document.createElement("td"); c.textContent = text == null ? "" : text; return c; }
  // Dates against today come from the API (due_in_days, due_text, last_measured_days_ago:
  // the service's UTC day), so every browser shows the same words.
  function dueText(p) {
    if (!p || (p.recommended_mileage_km == null && !p.recommended_date)) {
      if (p && p.mode && p.no_alarm_within_km != null) return "none within " + km(p.no_alarm_within_km) + " (measure again by then)";
      return p && p.mode ? "none within horizon" : "no forecast";
    }
    var when = p.recommended_date ? " · " + p.recommended_date : "";
    if (p.due_text) when += " (" + p.due_text + ")";
    return km(p.recommended_mileage_km) + when;
  }
  function ageText(p) {
    if (!p || p.last_measured_days_ago == null) return "never";
    var d = p.last_measured_days_ago;
    return d <= 0 ? "today" : d === 1 ? "1 day ago" : d + " days ago";
  }
  // Urgency: overdue first (most overdue first), then the soonest due, then no date by status.
  var SEVERITY = { alarm: 0, watch: 1, ok: 2, unknown: 3 };
  function dueDate(p) { return p && p.recommended_date ? p.recommended_date : "9999-99-99"; }
  function urgencyValue(p) {
    var days = p && p.due_in_days != null ? p.due_in_days : null;
    var sev = SEVERITY[(p && p.status) || "unknown"];
    if (days == null) return "1" + sev;
    return "0" + String(1000000 + days).padStart(8, "0");
  }

  // ---- fleet page: the Due column -----------------------------------------------------
  function fleetDue() {
    var table = $("fleet-table");
    if (!table) return;
    var plan = {};
    var planLoaded = false;  // "ready" only once the plan's data is in the cells
    var sortByDue = new URLSearchParams(window.location.search).get("sort") === "urgency";
    var th = document.querySelector("#fleet-table th[data-due]");
    var tbody = table.querySelector("tbody");
    var observer = new MutationObserver(function () { decorate(); });

    function decorate() {
      observer.disconnect();  // our own changes must not call us again
      tbody.querySelectorAll("tr").forEach(function (tr) {
        var p = plan[tr.getAttribute("data-key")];
        var cell = tr.querySelector("td.due");
        if (!cell) { cell = td(""); cell.className = "due"; tr.appendChild(cell); }
        cell.textContent = dueText(p);
        cell.classList.toggle("overdue", !!(p && p.due_in_days != null && p.due_in_days < 0));
        var age = tr.querySelector("td.measured");
        if (!age) { age = td(""); age.className = "measured"; tr.appendChild(age); }
        age.textContent = ageText(p);
        if (p && p.last_measured_at) age.title = "last measurement " + p.last_measured_at;
        tr.setAttribute("data-due", dueDate(p));
        tr.setAttribute("data-urgency", urgencyValue(p));
        tr.setAttribute("data-due-days", p && p.due_in_days != null ? String(p.due_in_days) : "");
        tr.setAttribute("data-due-km", p && p.recommended_mileage_km != null ? String(p.recommended_mileage_km) : "");
      });
      if (sortByDue) {
        var rows = Array.prototype.slice.call(tbody.querySelectorAll("tr"));
        rows.sort(function (a, b) {
          return a.getAttribute("data-urgency").localeCompare(b.getAttribute("data-urgency")) ||
            a.getAttribute("data-key").localeCompare(b.getAttribute("data-key"));
        });
        rows.forEach(function (r) { tbody.appendChild(r); });
      }
      observer.takeRecords();
      observer.observe(tbody, { childList: true });
      if (planLoaded && tbody.querySelector("tr")) document.body.setAttribute("data-due", "ready");
    }

    if (th) {
      th.classList.add("sortable");
      th.title = "sort by urgency: overdue first, then the soonest due";
      if (sortByDue) th.classList.add("sorted");
      th.addEventListener("click", function () {
        sortByDue = true;
        document.querySelectorAll("#fleet-table th").forEach(function (h) { h.classList.remove("sorted"); });
        th.classList.add("sorted");
        decorate();
      });
      document.querySelectorAll("#fleet-table th[data-sort]").forEach(function (h) {
        h.addEventListener("click", function () { sortByDue = false; th.classList.remove("sorted"); });
      });
    }
    observer.observe(tbody, { childList: true });

    function poll() {
      get(API + "/fleet/reprofiling-plan").then(function (body) {
        plan = {};
        (body.wheels || []).forEach(function (w) { plan[w.wheel] = w; });
        planLoaded = true;
        decorate();
      }).catch(function () { /* dashboard.js shows API errors */ })
        .then(function () { window.setTimeout(poll, POLL_MS); });
    }
    poll();
  }

  // ---- plan page -----------------------------------------------------------------------
  function planPage() {
    var params = new URLSearchParams(window.location.search);
    var trainset = params.get("trainset") || "";
    var q = trainset ? "?trainset=" + encodeURIComponent(trainset) : "";
    get(API + "/fleet/reprofiling-plan" + q).then(function (body) {
      var tbody = document.querySelector("#plan-table tbody");
      var rows = (body.wheels || []).map(function (w) {
        var tr = document.createElement("tr");
        tr.setAttribute("data-key", w.wheel);
        tr.setAttribute("data-date", w.recommended_date || "");
        tr.className = "status-" + w.status;
        var a = document.createElement("a");
        a.href = "/dashboard/wheels/" + encodeURIComponent(w.url_key);
        a.textContent = w.wheel;
        var first = document.createElement("td"); first.appendChild(a);
        var band = w.band_km || [];
        var date = td((w.recommended_date || "-") + (w.due_text ? " (" + w.due_text + ")" : ""));
        if (w.due_in_days != null && w.due_in_days < 0) date.className = "overdue";
        [first, td(w.status), td(km(w.recommended_mileage_km)), date,
         td(km(w.recommended_distance_km)),
         td(band[0] == null ? "" : km(band[0]) + " – " + (band[1] == null ? "beyond horizon" : km(band[1]))),
         td(w.limiting_threshold_text || w.limiting_threshold || "-"),
         td(w.calibration_text || w.calibration_source || "-"), td(w.mode || "no forecast"),
         td(ageText(w))]
          .forEach(function (c) { tr.appendChild(c); });
        return tr;
      });
      tbody.replaceChildren.apply(tbody, rows);
      $("plan-summary").textContent = rows.length + " wheels";
      document.body.setAttribute("data-loaded", "true");
    }).catch(function (err) {
      $("message").textContent = "Cannot load the plan: " + err.message + " (sign in with a key of the reader role or higher)";
      $("message").hidden = false;
      document.body.setAttribute("data-loaded", "error");
    });
    $("plan-csv").addEventListener("click", function () {
      get(API + "/fleet/reprofiling-plan" + q, "text/csv").then(function (csv) {
        var a = document.createElement("a");
        a.href = URL.createObjectURL(new Blob([csv], { type: "text/csv" }));
        a.download = "reprofiling-plan.csv";
        a.click();
      });
    });
  }

  // ---- wheel page: the forecast figure -------------------------------------------------
  function wheelForecast() {
    var div = $("fig-forecast");
    if (!div) return;
    var parts = window.location.pathname.split("/");
    var key = decodeURIComponent(parts[parts.length - 1]);
    function draw() {
      if (!window.Plotly) { window.setTimeout(draw, 500); return; }
      get(API + "/wheels/" + encodeURIComponent(key) + "/forecast/figures/trajectory")
        .then(function (fig) {
          return window.Plotly.newPlot(div, fig.data, fig.layout, { responsive: true, displaylogo: false });
        })
        .then(function () { div.setAttribute("data-drawn", "true"); })
        .catch(function (err) {
          div.textContent = "No forecast: " + err.message;
          div.setAttribute("data-drawn", "none");
        });
    }
    draw();
  }

  var page = document.body.getAttribute("data-page");
  if (page === "fleet") fleetDue();
  else if (page === "plan") planPage();
  else if (page === "wheel") wheelForecast();
})();
