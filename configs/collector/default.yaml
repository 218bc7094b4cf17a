# TorchRL collectors: Collector (workers: 1) or MultiSyncCollector (workers > 1 processes).
frames_per_batch: 64     # decision steps per batch (over all workers)
workers: 1
