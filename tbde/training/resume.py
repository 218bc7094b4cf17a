"""The settings a resumed run goes on with: the run's own, and only the changes the user allowed.

``resume=<run>`` alone continues with the checkpoint's config (the preset's overrides need not be
repeated). A setting the command line gives that differs from the run's is refused by name, unless
``allow_changes`` lists it (or a section holding it); an allowed change is kept in the run folder's
``resumes.yaml``, with the episode it took effect at, so the record of what the first episodes ran
with is never lost. `FREE` settings say how long and how loudly a run goes, not what it learns.
"""

from __future__ import annotations

import copy
import datetime
import pathlib

import yaml

from tbde.training.config import MOVED_KEYS

#: what a resume may change without asking: the budget, where the run writes and how it reports
FREE = ("resume", "out", "progress", "allow_changes", "trainer.episodes", "trainer.max_minutes", "logger")

RESUMES = "resumes.yaml"


def leaves(tree: dict, prefix: str = "") -> dict[str, object]:
    """``{"a.b": value}`` for every leaf of a nested dict (a list is one leaf)."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(leaves(value, name + "."))
        else:
            out[name] = value
    return out


def _under(key: str, sections) -> bool:
    return any(key == s or key.startswith(s + ".") for s in sections)


def _set(tree: dict, key: str, value) -> None:
    *path, last = key.split(".")
    for part in path:
        tree = tree.setdefault(part, {})
    tree[last] = value


def resumed_settings(saved: dict, requested: dict, explicit: set[str], allowed) -> tuple[dict, dict]:
    """(the config to run, ``{key: [run's value, new value]}`` of the allowed changes).

    ``saved``: the checkpoint's config; ``requested``: the command line's composed config;
    ``explicit``: the keys the command line set (its overrides, and what a group it picked sets).
    Raises ValueError naming every changed setting ``allowed`` does not cover."""
    have, want = leaves(saved), leaves(requested)
    known = set(want) | {k.rsplit(".", 1)[0] for k in want}
    unknown = [a for a in allowed if a not in known and not any(k.startswith(a + ".") for k in want)]
    if unknown:
        moved = "".join(f"; {a} is now {MOVED_KEYS[a]}" for a in unknown if a in MOVED_KEYS)
        raise ValueError(f"allow_changes: {unknown} are not settings of tbde-train (e.g. algo.lr_actor, env)"
                         + moved)
    run = copy.deepcopy(saved)
    if requested.get("algo", {}).get("name") != saved.get("algo", {}).get("name") and "algo.name" in explicit:
        run["algo"] = copy.deepcopy(requested["algo"])  # another objective: its own settings
    for key in sorted(explicit & set(want)):
        _set(run, key, copy.deepcopy(want[key]))
    for key in ("resume", "out", "progress", "allow_changes"):  # this command's, never the run's
        run[key] = copy.deepcopy(requested.get(key))
    changed = {k: [have[k], v] for k, v in leaves(run).items()
               if k in have and have[k] != v and not _under(k, FREE)}
    refused = sorted(k for k in changed if not _under(k, allowed))
    if refused:
        lines = "\n  - ".join(f"{k}: the run has {changed[k][0]!r}, the command asks for {changed[k][1]!r}"
                              for k in refused)
        raise ValueError(
            f"resume: these settings differ from the run's own:\n  - {lines}\n"
            f"Drop them to go on as the run did, or allow the change explicitly: "
            f"allow_changes=[{','.join(refused)}] (it is recorded in the run folder's {RESUMES})")
    return run, changed


def record_resume(out: pathlib.Path, episode: int, source: pathlib.Path, changes: dict) -> None:
    """Append this resume (the episode it goes on from, its checkpoint, the changes) to ``resumes.yaml``."""
    path = out / RESUMES
    history = yaml.safe_load(path.read_text()) if path.exists() else None
    history = history if isinstance(history, list) else []
    history.append({
        "episode": int(episode),
        "checkpoint": str(source),
        "at": datetime.datetime.now().isoformat(timespec="seconds"),
        "changes": {k: {"was": was, "now": now} for k, (was, now) in sorted(changes.items())},
    })
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(history, sort_keys=False))
    tmp.replace(path)
