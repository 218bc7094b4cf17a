"""Random command lines (issue 20): every setting of the four commands, given careless or hostile values,
is either accepted or refused with a message that names it: never a traceback of another kind. Configs
that pass are then run (tbde-explore on a small map) and must give an episode or a named refusal.

Deterministic (derandomized Hypothesis); ``TBDE_FUZZ_EXAMPLES=<n>`` runs more cases (docs/results.md
reports a long run)."""

from __future__ import annotations

import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("TBDE_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

#: what a careless or hostile user types (Hydra override syntax)
HOSTILE = ["-1", "0", "-1e9", "1e12", "nan", "inf", "-inf", "abc", "''", "true", "[]", "[1,-1]", "null",
           str(2**70), "0.5", "{}", "[abc]"]
#: refusals a command turns into one line (its main catches these); anything else is a crash
REFUSALS = (ValueError,)


def _leaves(name: str) -> list[str]:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tbde.cli.configs import CONFIG_DIR
    from tbde.training.resume import leaves

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = OmegaConf.to_container(compose(name), resolve=True)
    # paths: their own tests
    skip = ("ray.address", "resume", "init", "allow_changes", "out", "checkpoint", "video", "maps", "map")
    return sorted(k for k in leaves(cfg) if not any(k == s or k.startswith(s + ".") for s in skip))


def _named(err: BaseException, keys: list[str]) -> bool:
    text = str(err)
    cause = err.__cause__ or err.__context__
    text += " " + (str(cause) if cause else "")
    return any(k in text or k.rsplit(".", 1)[-1] in text for k in keys)


def _compose(compose_cfg, name, overrides):
    """As a command does: its group picks checked (tbde.cli.entry), then Hydra's composition."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from tbde.cli.configs import check_group_picks

    try:
        check_group_picks(overrides)
        return compose_cfg(name, *overrides), None
    except (OmegaConfBaseException, HydraException, *REFUSALS) as err:
        return None, err


@pytest.mark.slow  # 4 x 60 composed command lines: ~40 s
@pytest.mark.parametrize("name", ["train", "eval", "explore", "sim"])
def test_random_settings_are_accepted_or_refused_by_name(compose_cfg, name):
    keys = _leaves(name)

    @FUZZ
    @given(st.lists(st.tuples(st.sampled_from(keys), st.sampled_from(HOSTILE)), min_size=1, max_size=3,
                    unique_by=lambda kv: kv[0]))
    def case(pairs):
        overrides = [f"{k}={v}" for k, v in pairs]
        typed, err = _compose(compose_cfg, name, overrides)
        if err is not None:
            assert _named(err, [k for k, _ in pairs]), f"{overrides}: {type(err).__name__}: {err}"

    case()


@pytest.mark.slow
def test_random_explore_settings_run_or_are_refused_by_name(compose_cfg, tmp_path, monkeypatch):
    """What passes validation runs: an episode that ends (completed, exhausted or truncated) or a named
    refusal from the world, on a 40 x 40 map."""
    from tbde.cli.explore import explore

    keys = [k for k in _leaves("explore") if k.startswith("env.")] + ["seed", "map_seed", "method"]
    values = HOSTILE + ["0.3", "2", "3", "12", "0.05", "nearest_frontier", "assignment", "random_frontier"]
    monkeypatch.chdir(tmp_path)

    @settings(max_examples=max(EXAMPLES // 3, 10), deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(st.lists(st.tuples(st.sampled_from(keys), st.sampled_from(values)), min_size=1, max_size=3,
                    unique_by=lambda kv: kv[0]))
    def case(pairs):
        overrides = ["map_size=40", "env.sensor_range_m=1.5", f"out={tmp_path / 'o'}",
                     *[f"{k}={v}" for k, v in pairs]]
        typed, err = _compose(compose_cfg, "explore", overrides)
        if err is not None:
            assert _named(err, [k for k, _ in pairs] + ["env", "method"]), f"{overrides}: {err}"
            return
        try:
            summary = explore(typed)
        except REFUSALS:
            return  # the world's own refusals (placement, sensing) name what they refuse
        assert summary["outcome"] in ("completed", "exhausted", "truncated")
        cap = typed.env.time_cap_s(40 * 40 * 0.1 * 0.1)  # the map's area in m^2 (0.1 m cells)
        assert math.isfinite(summary["time_s"]) and summary["time_s"] <= cap + typed.env.tick_s(0.1)

    case()
