"""``collector=ray``: TorchRL's RayCollector, one remote collector (a `Collector` over one env) per
worker on a Ray cluster, while the learner stays in this process.

The remote collectors run the policy on their CPU and get the learner's weights through TorchRL's
``RayWeightSyncScheme`` (the Ray object store) every ``collector.weight_sync_every`` update
rounds. Batches are synchronous (``sync=True``): one ``frames_per_batch / workers`` segment from
every remote collector, stacked in worker order, the layout of the local MultiSyncCollector.
"""

from __future__ import annotations

import copy
import sys
import warnings

from tensordict import TensorDict

from tbde.config import RayConfig
from tbde.training.config import CollectorConfig

EXTRA = "pip install 'tbde[ray]'"


def require_ray():
    """The ray module, or a ValueError naming the field and the extra to install."""
    try:
        import ray
    except ImportError as err:
        raise ValueError(f"collector.backend=ray (collector=ray) needs Ray, which is not installed: {EXTRA} "
                         f"({err})") from None
    return ray


class RayRuntime:
    """Ray for one run: connects to ``ray.address`` or starts a local instance, and shuts down only
    what it started (a cluster's runtime is left running)."""

    def __init__(self, cfg: RayConfig):
        self.ray = require_ray()
        self.started = False
        if not self.ray.is_initialized():
            if cfg.address is not None:
                kwargs = {"address": cfg.address}
            else:
                kwargs = {"num_cpus": cfg.num_cpus, "include_dashboard": False}
            try:
                self.ray.init(**kwargs, log_to_driver=False)
            except ConnectionError as err:
                raise ValueError(f"ray.address={cfg.address!r}: no Ray cluster there ({err}); start one with "
                                 "`ray start --head`, or leave ray.address null for a local one") from None
            self.started = True

    def close(self) -> None:
        if self.started and self.ray.is_initialized():
            self.ray.shutdown()
        self.started = False


def make_ray_collector(cfg: CollectorConfig, ray_cfg: RayConfig, factories: list, policy):
    """A synchronous RayCollector over ``factories`` (Ray must be initialised: `RayRuntime`)."""
    require_ray()
    from torchrl.collectors import Collector
    from torchrl.weight_update import RayWeightSyncScheme

    with warnings.catch_warnings():  # TorchRL's own deprecated updaters, defined on import (see collectors)
        warnings.filterwarnings("ignore", r"Creating \w+ which inherits from WeightUpdaterBase",
                                DeprecationWarning)
        from torchrl.collectors.distributed import RayCollector

    local = copy.deepcopy(policy).cpu()  # what each remote collector unpickles: no CUDA tensor
    collector = RayCollector(
        factories, local, frames_per_batch=cfg.frames_per_batch, total_frames=sys.maxsize, sync=True,
        collector_class=Collector, num_collectors=len(factories),
        collector_kwargs={"policy_device": "cpu", "env_device": "cpu", "storing_device": "cpu"},
        remote_configs={"num_cpus": cfg.cpus_per_worker, "num_gpus": 0},
        weight_sync_schemes={"policy": RayWeightSyncScheme()},  # through the Ray object store
    )
    push_weights(collector, policy)  # TorchRL's weight sync starts on the first push
    return collector


def push_weights(collector, policy) -> None:
    """The learner's current policy weights to every remote collector (as CPU tensors)."""
    collector.update_policy_weights_(TensorDict.from_module(policy).data.to("cpu"))


def remote_weights(collector) -> list[dict]:
    """Each remote collector's policy weights (the state_dict of its policy), for checks."""
    return [sd["policy_state_dict"] for sd in collector.state_dict()]
