// Sortable leaderboard tables: click (or Enter on) a header with data-sort="number|text".
// Cells sort by their data-value attribute (empty = undefined, always last), else their text.
(function () {
  "use strict";
  function key(cell) {
    var v = cell.getAttribute("data-value");
    return v === null ? cell.textContent.trim() : v;
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    var heads = table.tHead.rows[0].cells;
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
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = key(a.cells[col]), y = key(b.cells[col]);
          if (x === "" || y === "") { return (x === "") - (y === ""); }
          if (kind === "number") { return dir * (parseFloat(x) - parseFloat(y)); }
          return dir * x.localeCompare(y);
        });
        rows.forEach(function (r) { body.appendChild(r); });
      }
      th.addEventListener("click", sort);
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); }
      });
    });
  });
  // Filters: rows carry data-role / data-focus / data-depth / data-source; a select narrows every table.
  var form = document.getElementById("filters");
  if (form) {
    form.hidden = false;
    var selects = form.querySelectorAll("select[data-filter]");
    var count = form.querySelector(".filter-count");
    function apply() {
      var shown = 0, total = 0;
      document.querySelectorAll("table.board tbody tr[data-role]").forEach(function (row) {
        var ok = true;
        Array.prototype.forEach.call(selects, function (sel) {
          var want = sel.value, key = sel.getAttribute("data-filter");
          if (!want) { return; }
          var have = row.getAttribute("data-" + key) || "";
          if (key === "role" ? have.split(" ").indexOf(want) < 0 : have !== want) { ok = false; }
        });
        row.hidden = !ok;
        total += 1;
        if (ok) { shown += 1; }
      });
      if (count) { count.textContent = shown === total ? "" : shown + " of " + total + " rows shown"; }
    }
    Array.prototype.forEach.call(selects, function (sel) { sel.addEventListener("change", apply); });
    form.addEventListener("submit", function (e) { e.preventDefault(); });
  }
})();
