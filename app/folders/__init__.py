"""Files in and out: the adapters between the pure core and folders on disk.

The core (:mod:`app.motion`, :mod:`app.style`) takes and returns text, bytes and arrays and
never touches the file system (``tests/test_core_purity.py`` keeps it so). Reading and
writing files lives here, used by the offline CLI (:mod:`app.cli`) and by the services that
export and import folders (:mod:`app.services.datasets`):

- :mod:`app.folders.dataset`: the DATASET folder (fragments, blends, labels) and the
  folder side of blend generation (the plan itself is :mod:`app.style.blend_plan`);
- :mod:`app.folders.artifacts`: model artefact files.
"""
