"""``engsim serve``: a local web app to edit a mount layout and see its modes update as you type.

- :mod:`engsim.web.server` -- the Starlette app (:func:`~engsim.web.server.create_app`,
  :class:`~engsim.web.server.ServeOptions`): the page, the HTTP API and its safety checks
- :mod:`engsim.web.session` -- the tabs, solving a model as ``engsim solve --json``, the scene and
  forced-response curve, the background jobs and their progress
- :mod:`engsim.web.document` -- a model's TOML text edited field by field (the fields' dotted names)

The page itself (``static/``: index.html, app.js, app.css, the vendored three.js) is served as files.
"""
