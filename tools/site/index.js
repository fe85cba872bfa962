// Filters of index.html: session, object and QA status (rows carry data-session, data-objects, data-status).
(function () {
  'use strict';
  var session = document.getElementById('filter-session');
  var object = document.getElementById('filter-object');
  var status = document.getElementById('filter-status');
  var shown = document.getElementById('shown');
  var rows = Array.prototype.slice.call(document.querySelectorAll('#takes tr.take'));
  function apply() {
    var n = 0;
    rows.forEach(function (r) {
      var ok = (!session.value || r.dataset.session === session.value) &&
               (!object.value || (' ' + r.dataset.objects + ' ').indexOf(' ' + object.value + ' ') >= 0) &&
               (!status.value || r.dataset.status === status.value);
      r.hidden = !ok;
      if (ok) n++;
    });
    shown.textContent = n + ' of ' + rows.length + ' takes';
  }
  [session, object, status].forEach(function (s) { s.addEventListener('change', apply); });
  apply();
})();
