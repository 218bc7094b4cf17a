# collector=ray: TorchRL's RayCollector, one remote collector per worker (one env each) on the Ray
# cluster of ray.address (null: a local Ray instance of ray.num_cpus CPUs); the learner stays here.
#   tbde-train collector=ray collector.workers=8 ray.address=auto
defaults:
  - default
backend: ray
workers: 2
