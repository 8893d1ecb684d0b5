"""The benchmark's backends: ``local`` (a process pool) and ``ray``, one module each.

Each is a generator ``run_<backend>(specs, count, workers, limit, ...)`` that yields one
:data:`eval.worker.Result` per episode as it finishes (:func:`eval.backends.local.run_local`,
:func:`eval.backends.ray.run_ray`); :mod:`eval.backends.common` holds what both share.
"""
