"""What a planner takes home of any route network: a GTFS feed (and its import), an interactive
map, figures, and self-contained HTML pages (issue 11). Depends only on data, network and sim,
so every floor above may use it.

- `geo`: the city's coordinate reference system, checked against its nodes; x/y ⇄ lon/lat.
- `gtfs`: export a network with its frequencies as a GTFS feed; the checked reading of a feed.
- `gtfs_import`: a feed's trip patterns as a route network (`--routes feed.zip`).
- `webmap`: the interactive Leaflet map (folium), offline-capable.
- `html_page`: the blocks of every report.html and the page of `transitnet simulate --report`
  (an experiment's page is `experiments.reports`).
- `figures`: matplotlib's object API (no pyplot): the static route map, PNG writing.
- `console_text`: text from data made safe to print through Rich.
- `escape`: escaping for HTML and Markdown; `screenshot`: a page's picture in headless Chromium.
"""
