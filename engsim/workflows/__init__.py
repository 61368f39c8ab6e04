"""End-to-end tasks that span the layers: compute with the analysis, the simulation and the renderer,
then write with the report package.  The CLI's commands and the top-level Python API call these.

- :mod:`engsim.workflows.inputs` -- reading a user's input file: parsed, then checked (singular stiffness)
- :mod:`engsim.workflows.report` -- the HTML report: every result computed first, then rendered
- :mod:`engsim.workflows.batch` -- a batch of verifications: the studies' runner handed MuJoCo's verifier
"""
