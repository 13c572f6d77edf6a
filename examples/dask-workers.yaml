# dask settings for workers started by hand for --scheduler (docs/experiments.md, "Workers"):
#   DASK_CONFIG=examples/dask-workers.yaml dask worker tcp://HOST:8786 --nthreads 1 --nworkers 2
# the same as ghmpc.experiments.execution.WORKER_CONFIG, which the local clusters use
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
  worker:
    profile:
      enabled: false
