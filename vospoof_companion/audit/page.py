"""audit.html: the table as one self-contained page (no CDN, no files beside it but the thumbnails).

The rows come in audit.csv's order (flights with declarations first) and with its cells' exact text; a
few lines of inline JavaScript sort by any column when its header is clicked (numbers as numbers, empty
cells last), and `audit.html#sort=COLUMN` (or `#sort=-COLUMN`, descending) opens the page sorted.
"""

from __future__ import annotations

import html
import urllib.parse
from pathlib import Path

from vospoof_companion.audit.table import COLUMNS, FlightRow, cells, ordered

STYLE = """
body { font: 13px system-ui, sans-serif; margin: 1em; }
table { border-collapse: collapse; }
th, td { border: 1px solid #ccc; padding: 2px 5px; text-align: left; vertical-align: top; }
th { background: #eee; cursor: pointer; position: sticky; top: 0; }
tr.declared td { background: #fdd; }
tr.error td { background: #ffd; }
td.plots img { height: 60px; }
"""

SCRIPT = """
(function () {
  var table = document.getElementById("audit"), body = table.tBodies[0];
  var heads = table.tHead.rows[0].cells, dir = {};
  function key(row, i) {
    var t = row.cells[i].textContent, n = Number(t);
    return t === "" ? null : (isNaN(n) ? t : n);
  }
  function sortBy(i, desc) {
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a, i), y = key(b, i);
      if (x === y) return 0;
      if (x === null) return 1;
      if (y === null) return -1;
      if (typeof x !== typeof y) { x = String(x); y = String(y); }
      return (x < y ? -1 : 1) * (desc ? -1 : 1);
    });
    rows.forEach(function (r) { body.appendChild(r); });
  }
  Array.prototype.forEach.call(heads, function (th, i) {
    if (!th.dataset.col) return;
    th.addEventListener("click", function () { dir[i] = !dir[i]; sortBy(i, !dir[i]); });
  });
  var m = /^#sort=(-?)(\\w+)$/.exec(location.hash);
  if (m) Array.prototype.forEach.call(heads, function (th, i) {
    if (th.dataset.col === m[2]) sortBy(i, m[1] === "-");
  });
})();
"""


def write_page(path: Path, rows: list[FlightRow], title: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page(rows, title))
    tmp.replace(path)


def page(rows: list[FlightRow], title: str) -> str:
    e = html.escape
    head = "".join(f'<th data-col="{c}">{e(c)}</th>' for c in COLUMNS) + "<th>plots</th>"
    body = "\n".join(_row(r) for r in ordered(rows))
    declared = sum(r.declared for r in rows)
    errors = sum(bool(r.error) for r in rows)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{e(title)}</title><style>{STYLE}</style></head><body>\n"
        f"<h1>{e(title)}</h1>\n<p>{len(rows)} flights: {declared} with spoofing declared, "
        f"{errors} could not be judged, {len(rows) - declared - errors} clean. "
        "Click a column's header to sort by it.</p>\n"
        f'<table id="audit"><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>\n'
        f"<script>{SCRIPT}</script>\n</body></html>\n"
    )


def _row(r: FlightRow) -> str:
    e = html.escape
    c = cells(r)
    kind = "declared" if r.declared else "error" if r.error else "clean"
    tds = "".join(f"<td>{e(c[k])}</td>" for k in COLUMNS)
    plots = "".join(
        f'<a href="{e(u)}"><img src="{e(u)}" alt="{name}" loading="lazy"></a>'
        for name, u in (("report", relative_url(r.report_png)), ("track", relative_url(r.track_png)))
        if u
    )
    return f'<tr class="{kind}">{tds}<td class="plots">{plots}</td></tr>'


def relative_url(path: str) -> str:
    """A path below --out as a link that can only be relative: `./` first and every character but
    letters, digits, `/` and `-._~` percent-encoded, so a folder named `javascript:alert(1)` is a
    folder, not a script."""
    return "./" + urllib.parse.quote(path, safe="/") if path else ""
