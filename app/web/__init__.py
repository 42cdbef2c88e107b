"""The HTML dashboard: plain HTML + JavaScript pages served by FastAPI (no build step).

The pages carry no data; their script calls the JSON API with the API key the user entered
(kept in ``localStorage``) or passed once as ``?key=``. plotly.js is served from the installed
plotly Python package, so the browser always gets the plotly.js that matches the figure JSON.
"""
