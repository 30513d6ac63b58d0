"""Deployment: an exported policy as a ``Searcher`` a robot runs with numpy, pydantic and onnxruntime alone.

- ``saccl.deploy.searcher``: ``Searcher.load(DIR, site=...)``, ``reset()``, ``step(...) -> Command``.
- ``saccl.deploy.bundle``: the exported folder and its checksums; ``saccl.deploy.site``: the site file.
- ``saccl.deploy.parity``: replay recorded env episodes through the searcher and compare.
- ``saccl.deploy.drivelog``: a robot's log (time, pose, CPM, ranges) through the searcher's estimator.
- ``saccl.deploy.export``: the torch side, ``python eval/export.py``; the only module here that needs torch.

docs/deploy.md is the guide.
"""

from saccl.deploy.searcher import Command, Searcher

__all__ = ["Command", "Searcher"]
