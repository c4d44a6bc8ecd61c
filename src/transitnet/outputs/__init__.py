"""What a planner takes home: a GTFS feed of a route network (and its import), an interactive
map, and one self-contained HTML report of a simulation or an experiment (issue 11).

- `geo`: the city's coordinate reference system, checked against its nodes; x/y ⇄ lon/lat.
- `gtfs`: export a network with its frequencies as a GTFS feed; read a feed back as a network.
- `webmap`: the interactive Leaflet map (folium), offline-capable.
- `html_report`: report.html of `transitnet simulate --report` and `transitnet experiment`.
"""
