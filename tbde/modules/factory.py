"""Build TBDE-Net's actor and critic from a model config (``configs/model/*.yaml``)."""

from __future__ import annotations

from collections.abc import Mapping

from tbde.modules.critic import make_critic
from tbde.modules.policy import make_policy

ENCODER_KEYS = {"transformer": ("d_model", "n_layers", "n_heads", "grid", "pool"), "cnn": ("d_model",)}
MODEL_KEYS = {
    "name",
    "encoder",
    "memory",
    "share_params",
    "distances",
    "d_model",
    "n_layers",
    "n_heads",
    "grid",
    "pool",
    "mlp_hidden",
    "lstm_hidden",
    "head",
    "critic",
    "cnn",
}

CRITIC_KEYS = {"mlp_hidden", "head_hidden", "action_features", "linear_travel"}


def _encoder_kwargs(cfg: Mapping) -> dict:
    kind = cfg["encoder"]
    if kind not in ENCODER_KEYS:
        raise ValueError(f"model.encoder must be one of {sorted(ENCODER_KEYS)}, got {kind!r}")
    kw = {k: cfg[k] for k in ENCODER_KEYS[kind]}
    if kind == "cnn":
        cnn = dict(cfg.get("cnn") or {})
        kw.update(channels=tuple(cnn.get("channels", (32, 64, 64, 64))), pooled=int(cnn.get("pooled", 4)))
    return kw


def check_model_config(cfg: Mapping) -> None:
    """Unknown keys and out-of-range sizes raise ValueError naming the field."""
    unknown = set(cfg) - MODEL_KEYS
    if unknown:
        raise ValueError(f"unknown model config keys {sorted(unknown)}; allowed: {sorted(MODEL_KEYS)}")
    unknown = set(cfg.get("critic") or {}) - CRITIC_KEYS
    if unknown:
        raise ValueError(f"unknown model.critic keys {sorted(unknown)}; allowed: {sorted(CRITIC_KEYS)}")
    if cfg["pool"] not in ("mean", "flatten"):
        raise ValueError(f"model.pool must be 'mean' or 'flatten', got {cfg['pool']!r}")
    if cfg["memory"] not in ("lstm", "none"):
        raise ValueError(f"model.memory must be 'lstm' or 'none', got {cfg['memory']!r}")
    for key in ("d_model", "n_layers", "n_heads", "grid"):
        if int(cfg[key]) < 1:
            raise ValueError(f"model.{key} must be >= 1, got {cfg[key]}")
    if cfg["encoder"] == "transformer" and int(cfg["d_model"]) % int(cfg["n_heads"]):
        raise ValueError(
            f"model.d_model ({cfg['d_model']}) must be divisible by model.n_heads ({cfg['n_heads']})"
        )
    if cfg.get("lstm_hidden") is not None and int(cfg["lstm_hidden"]) < 1:
        raise ValueError(f"model.lstm_hidden must be >= 1 or null, got {cfg['lstm_hidden']}")


def build_actor_critic(cfg: Mapping, map_shape: tuple[int, int], n_agents: int):
    """(actor, critic) for a team of ``n_agents`` on ``map_shape`` maps, sized by ``cfg``."""
    check_model_config(cfg)
    enc = _encoder_kwargs(cfg)
    head = dict(cfg.get("head") or {})
    head_kwargs = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in head.items()}
    shared = bool(cfg.get("share_params", False))
    distances = bool(cfg.get("distances", False))
    actor = make_policy(
        map_size=tuple(map_shape),
        encoder=cfg["encoder"],
        memory=cfg["memory"],
        mlp_hidden=tuple(cfg["mlp_hidden"]),
        lstm_hidden=cfg.get("lstm_hidden"),
        n_agents=n_agents,
        share_params=shared,
        head_kwargs=head_kwargs,
        distances=distances,
        **enc,
    )
    critic_cfg = dict(cfg.get("critic") or {})
    critic = make_critic(
        map_size=tuple(map_shape),
        encoder=cfg["encoder"],
        n_agents=n_agents,
        share_params=shared,
        mlp_hidden=tuple(critic_cfg.get("mlp_hidden", cfg["mlp_hidden"])),
        head_hidden=tuple(critic_cfg.get("head_hidden", (256,))),
        action_features=bool(critic_cfg.get("action_features", True)),
        linear_travel=bool(critic_cfg.get("linear_travel", False)),
        distances=distances,
        **enc,
    )
    return actor, critic
