// The goodbody dashboard's only script: every few seconds it fetches the page it is on
// again and swaps in the new <main>, so numbers stay live without a reload. When the
// server does not answer with the page (logged out, coordinator gone), <main> is marked
// stale and the script tries again less often.
(function () {
  "use strict";
  var main = document.querySelector("main[data-refresh]");
  if (!main) return;
  var every = parseInt(main.getAttribute("data-refresh"), 10) || 3000;
  function refresh() {
    fetch(window.location.href, { credentials: "same-origin", redirect: "manual", cache: "no-store" })
      .then(function (r) {
        if (r.status !== 200) throw new Error("status " + r.status);
        return r.text();
      })
      .then(function (text) {
        var next = new DOMParser().parseFromString(text, "text/html").querySelector("main");
        if (next) main.innerHTML = next.innerHTML;
        main.removeAttribute("data-stale");
        window.setTimeout(refresh, every);
      })
      .catch(function () {
        main.setAttribute("data-stale", "true");
        window.setTimeout(refresh, every * 4);
      });
  }
  window.setTimeout(refresh, every);
})();
