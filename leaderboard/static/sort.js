// Sortable leaderboard tables: click (or Enter on) a header with data-sort="number|text".
// Cells sort by their data-value attribute (empty = undefined, always last), else their text.
// A row with data-follows stays under the row before it (the HGN table's other calibrators and
// references); in a table.degenerate-last a row with a non-empty data-degenerate sorts after the others.
(function () {
  "use strict";
  function key(cell) {
    var v = cell.getAttribute("data-value");
    return v === null ? cell.textContent.trim() : v;
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    var heads = table.tHead.rows[0].cells;
    var degenerateLast = table.classList.contains("degenerate-last");
    Array.prototype.forEach.call(heads, function (th, col) {
      var kind = th.getAttribute("data-sort");
      if (!kind) { return; }
      th.tabIndex = 0;
      th.classList.add("sortable-head");
      function sort() {
        var current = th.getAttribute("aria-sort");
        var first = th.getAttribute("data-first") === "desc" ? -1 : 1;
        var dir = current === "ascending" ? -1 : current === "descending" ? 1 : first;
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", dir === 1 ? "ascending" : "descending");
        var body = table.tBodies[0];
        var groups = [];
        Array.prototype.forEach.call(body.rows, function (r) {
          if (r.hasAttribute("data-follows") && groups.length) { groups[groups.length - 1].push(r); }
          else { groups.push([r]); }
        });
        groups.sort(function (ga, gb) {
          var a = ga[0], b = gb[0];
          if (degenerateLast) {
            var da = a.getAttribute("data-degenerate") ? 1 : 0, db = b.getAttribute("data-degenerate") ? 1 : 0;
            if (da !== db) { return da - db; }
          }
          var x = key(a.cells[col]), y = key(b.cells[col]);
          if (x === "" || y === "") { return (x === "") - (y === ""); }
          if (kind === "number") { return dir * (parseFloat(x) - parseFloat(y)); }
          return dir * x.localeCompare(y);
        });
        groups.forEach(function (g) { g.forEach(function (r) { body.appendChild(r); }); });
      }
      th.addEventListener("click", sort);
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); }
      });
    });
  });
  // Filters: rows carry data-role / data-focus / data-depth / data-pretraining / data-source (space-separated
  // values: an HGN pair row has both entries') and data-search; the selects and the search box narrow every
  // table, and the address's query string keeps them (?role=edge&q=clip), read on load.
  var form = document.getElementById("filters");
  if (form) {
    form.hidden = false;
    var selects = form.querySelectorAll("select[data-filter]");
    var search = form.querySelector("[data-search-box]");
    var toggle = document.getElementById("hgn-all");
    var count = form.querySelector(".filter-count");
    var params = new URLSearchParams(window.location.search);
    Array.prototype.forEach.call(selects, function (sel) {
      var want = (params.get(sel.getAttribute("data-filter")) || "").replace(/[^a-z-]/g, "");
      if (want && sel.querySelector("option[value='" + want + "']")) { sel.value = want; }
    });
    if (search && params.get("q")) { search.value = params.get("q"); }
    if (toggle && params.get("all") === "1") { toggle.checked = true; }
    function remember() {
      var out = new URLSearchParams();
      Array.prototype.forEach.call(selects, function (sel) {
        if (sel.value) { out.set(sel.getAttribute("data-filter"), sel.value); }
      });
      if (search && search.value.trim()) { out.set("q", search.value.trim()); }
      if (toggle && toggle.checked) { out.set("all", "1"); }
      var query = out.toString();
      try {
        window.history.replaceState(null, "", window.location.pathname + (query ? "?" + query : "") + window.location.hash);
      } catch (e) { /* file:// in some browsers: the view still filters */ }
    }
    function apply() {
      var shown = 0, total = 0;
      var words = search ? search.value.trim().toLowerCase().split(/\s+/).filter(Boolean) : [];
      document.querySelectorAll("table.board tbody tr[data-role]").forEach(function (row) {
        var ok = true;
        Array.prototype.forEach.call(selects, function (sel) {
          var want = sel.value, name = sel.getAttribute("data-filter");
          if (!want) { return; }
          var have = (row.getAttribute("data-" + name) || "").split(" ");
          if (have.indexOf(want) < 0) { ok = false; }
        });
        var text = row.getAttribute("data-search") || "";
        words.forEach(function (w) { if (text.indexOf(w) < 0) { ok = false; } });
        row.hidden = !ok;
        var next = row.nextElementSibling;
        while (next && next.hasAttribute("data-follows")) { next.hidden = !ok; next = next.nextElementSibling; }
        total += 1;
        if (ok) { shown += 1; }
      });
      if (count) { count.textContent = shown === total ? "" : shown + " of " + total + " rows shown"; }
    }
    function changed() { apply(); remember(); }
    Array.prototype.forEach.call(selects, function (sel) { sel.addEventListener("change", changed); });
    if (search) { search.addEventListener("input", changed); }
    if (toggle) { toggle.addEventListener("change", remember); }
    form.addEventListener("submit", function (e) { e.preventDefault(); });
    apply();
  }
  // A cue where a table has more columns than its box shows: the box gets class "more-right" and a
  // "scroll for more →" hint before it.
  function cue() {
    document.querySelectorAll("[data-scroll-hint]").forEach(function (box) {
      var hint = box.previousElementSibling;
      if (!hint || !hint.classList.contains("scroll-hint")) {
        hint = document.createElement("p");
        hint.className = "scroll-hint";
        hint.setAttribute("aria-hidden", "true");
        hint.textContent = "scroll for more →";
        box.parentNode.insertBefore(hint, box);
      }
      var more = box.scrollWidth - box.clientWidth - box.scrollLeft > 2;
      box.classList.toggle("more-right", more);
      hint.hidden = box.scrollWidth <= box.clientWidth + 2;
    });
  }
  document.querySelectorAll("[data-scroll-hint]").forEach(function (box) {
    box.addEventListener("scroll", cue, { passive: true });
  });
  window.addEventListener("resize", cue);
  cue();
  // Copy buttons next to commands.
  document.querySelectorAll("button.copy[data-copy]").forEach(function (button) {
    var source = document.getElementById(button.getAttribute("data-copy"));
    if (!source || !navigator.clipboard) { return; }
    button.hidden = false;
    button.addEventListener("click", function () {
      navigator.clipboard.writeText(source.textContent).then(function () {
        button.textContent = "copied";
        window.setTimeout(function () { button.textContent = "copy"; }, 1500);
      }, function () { button.textContent = "select and copy"; });
    });
  });
})();
