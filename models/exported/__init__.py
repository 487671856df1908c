"""Exported networks: the depth generator and the controllers' incremental step as ``.onnx`` files with a
``manifest.json``, what a companion computer flies with ONNX Runtime alone.

* :mod:`~models.exported.manifest`: the manifest's format, writing it, reading and checking it (hashes, version,
  files) before anything flies;
* :mod:`~models.exported.runtime`: :class:`ExportedDepth` and :class:`ExportedPolicy`, the files run by ONNX
  Runtime (no torch);
* :mod:`~models.exported.export`: ``uav-oa export onnx``, the ``.pt`` checkpoints traced into those files (torch);
* :mod:`~models.exported.cli`: its parser.

Importing this package imports none of them.
"""

__all__: list[str] = []
