"""Migrate an experiment store (and its checkpoints' configs) from config format 1 to format 2.

    python scripts/migrate_store.py runs/experiments            # the store under runs/experiments/store
    python scripts/migrate_store.py runs/experiments --dry-run  # say what would move, change nothing

Format 1 is the config of bipedjax up to commit 8b000ed (`bipedjax.config.io.FORMAT_1_COMMIT`):
per-coefficient reward fields and seven reward names, a switch and a std per noise kind, TD3's
settings in `algos.td3`, store keys normalized by compatibility rules. Format 2 stores a reward as
a named table and its scales, the noise as a std table, and keys an arm by the hash of its whole
config. This script is the one place that knows format 1: it runs once over a store, then the
product reads format 2 only.

Each stored arm's config.json is read as format 1 read it (fields a config predates take the
values that reproduced the behaviour before them; the others format 1's last defaults) and
converted to the format-2 config of the same fields. Where that config computes the same runs as
an arm of today's built-in experiments (the claims and the recipe) it takes that arm's config:
they may differ only in a TD target bound or a learning-rate annealing that acts in neither
within the budget (format 1's keys treated those as absent). The arm's folder is renamed to its
new config's key, and every checkpoint's saved config is rewritten alike (its paths moved with
the folder). Arms that used a lever format 2 no longer has (corner-
sphere feet, critic layer norm, a Huber critic, Gaussian or decaying action noise, the
step_length term, solver settings other than the model's) stay where they are, in format 1, and
are listed: check out 8b000ed to use them.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
from pathlib import Path
from typing import Any, Dict, List, Tuple

FORMAT1_DEFAULTS: Dict[str, Dict[str, Any]] = {
    "env": {"model_path": "models/biped.xml", "foot_contacts": "box", "physics_dt": 0.005, "control_dt": 0.025,
            "episode_seconds": 20.0, "solver_iterations": 3, "solver_ls_iterations": 6, "init_hip_height": 0.18,
            "reset_randomize": 0.0, "reset_foot_offset": 0.05, "reset_velocity_prob": 0.5, "reset_forward_speed": 0.05,
            "reset_lateral_speed": 0.025, "init_joint_noise": 0.15, "fall_height": 0.1, "max_lateral": 1.0,
            "max_roll": 0.7854, "max_pitch": 0.7854, "max_yaw": 0.7854, "max_qvel": 100.0},
    "reward": {"name": "r1-swing", "r1_forward_velocity": 1.0, "r1_lateral_position": 3.0, "r1_height": 50.0,
               "r1_alive": 25.0, "r1_prev_action": 0.02, "k1": 1.0, "k2": 0.05, "k3": 0.05, "k4": 0.001, "k5": 3.0,
               "k6": 50.0, "k7": 25.0, "k8": 0.02, "k9": 1.0, "b1": 2.0, "b2": 1.0, "b3": 1.0, "b4": 3.0, "b5": 1.0,
               "b6": 1.0, "b7": 0.3, "b8": 0.005, "b9": 0.01, "r3_speed_capped": True, "r3_feet_air_time": 10.0,
               "touchdown_height": 0.001, "min_air_time": 0.05, "air_time_target": 0.1, "forward_speed_cap": 0.35,
               "extra_scales": {}},
    "randomize": {"enabled": True, "contact_stiffness": True, "contact_stiffness_std": 0.1, "contact_damping": True,
                  "contact_damping_std": 0.1, "friction": True, "friction_std": 0.1, "leg_length": False,
                  "leg_length_std": 0.1, "foot_size": False, "foot_size_std": 0.1, "torso_size": False,
                  "torso_size_std": 0.1, "mass": False, "mass_std": 0.1, "min_scale": 0.5, "max_scale": 1.5},
    "agent": {"algo": "td3", "actor_hidden": [256, 256], "critic_hidden": [256, 256], "actor_final_init": 0.005,
              "critic_final_init": 0.005, "actor_lr": 0.0003, "critic_lr": 0.0003, "actor_l2": 1e-05,
              "critic_l2": 0.0002, "grad_clip": 1.0, "discount": 0.99, "batch_size": 256, "tau": 0.005,
              "critic_layer_norm": False, "critic_huber_delta": 0.0, "critic_target_range": [-50.0, 50.0],
              "critic_target_range_from": 2000000, "mirror_batches": True, "actor_mirror_loss": 1.0,
              "policy_average": 0.0, "act_with_average": False, "normalize_observations": True},
    "algos": {"td3": {"policy_delay": 2, "target_noise": 0.2, "target_noise_clip": 0.5},
              "td3c51": {"num_atoms": 101, "v_min": -20.0, "v_max": 60.0}},
    "exploration": {"noise": "ou", "theta": 1.0, "mu": 0.0, "sigma": 0.1, "sigma_decay": 0.0, "sigma_min": 0.0,
                    "env_sigma_range": [0.01, 0.3]},
    "train": {"num_envs": 64, "total_steps": 2000000, "seed": 0, "num_seeds": 1, "updates_per_step": 4,
              "warmup_steps": 25600, "lr_anneal_to": 0.1, "lr_anneal_start": 2000000, "lr_anneal_steps": 1000000,
              "replay_capacity": 1000000, "chunk_iterations": 50, "log_interval": 100000,
              "checkpoint_interval": 500000, "max_to_keep": 3, "eval_interval": 100000, "eval_episodes": 20,
              "eval_seed": 1000, "ckpt_dir": "ckpt", "save_replay": False, "resume": None, "progress": True,
              "tensorboard": True, "devices": 1, "parallel": "auto"},
}
"""Format 1's defaults at its last commit (its `Config()`, the model named relative to the checkout)."""

FORMAT1_ABSENT = {
    "env.reset_randomize": 0.0, "agent.critic_layer_norm": False, "agent.mirror_batches": False,
    "train.eval_interval": 0, "exploration.env_sigma_range": [], "train.lr_anneal_to": 1.0,
    "agent.normalize_observations": False, "agent.actor_mirror_loss": 0.0, "agent.critic_huber_delta": 0.0,
    "agent.critic_target_range": [], "agent.critic_target_range_from": 0, "reward.r3_speed_capped": False,
    "reward.r3_feet_air_time": 0.0,
}
"""Format 1's reading of a field its config predates: the value that behaved as before the field."""
FORMAT1_MOVED = {"agent.policy_delay": "algos.td3.policy_delay", "agent.target_noise": "algos.td3.target_noise",
                 "agent.target_noise_clip": "algos.td3.target_noise_clip"}
R3_UNTUNED = {"b1": 1.0, "b2": 1.0, "b3": 1.0, "b4": 1.0, "b5": 1.0, "b6": 1.0, "b7": 1.0, "b8": 0.01, "b9": 0.02}
NOISE_KINDS = ("contact_stiffness", "contact_damping", "friction", "leg_length", "foot_size", "torso_size", "mass")


class MigrationError(ValueError):
    """An arm that format 2 cannot express (a removed lever)."""


def read_format1(saved: Dict[str, Any]) -> Dict[str, Any]:
    """A format-1 config dict completed as format 1 read it."""
    data = copy.deepcopy(saved)
    for old, new in FORMAT1_MOVED.items():
        section, name = old.split(".")
        if name in data.get(section, {}):
            _, sub, new_name = new.split(".")
            data.setdefault("algos", {}).setdefault(sub, {})[new_name] = data[section].pop(name)
    for path, value in FORMAT1_ABSENT.items():
        section, name = path.split(".")
        if isinstance(data.get(section), dict):
            data[section].setdefault(name, value)
    out = copy.deepcopy(FORMAT1_DEFAULTS)
    for section, values in data.items():
        if section == "algos":
            for sub, fields in values.items():
                out["algos"][sub].update(fields)
        else:
            out[section].update(values)
    return out


def format1_table(r: Dict[str, Any]) -> List[Tuple[str, float]]:
    """A format-1 reward's (term, scale) in the order it summed them (its table, then extra_scales)."""
    def r1():
        return {"forward_velocity": r["r1_forward_velocity"], "lateral_position_sq": -r["r1_lateral_position"],
                "height_sq": -r["r1_height"], "alive": r["r1_alive"], "prev_action_effort": -r["r1_prev_action"]}

    def r3(b, capped, air):
        t = {"forward_velocity": b["b1"], "lateral_velocity_sq": -b["b2"], "vertical_velocity_sq": -b["b3"],
             "pitch_sq": -b["b4"] * b["b5"], "roll_sq": -b["b4"] * b["b6"], "yaw_sq": -b["b4"] * b["b7"],
             "vertical_accel_abs": -b["b8"], "torque_effort": -b["b9"]}
        if capped:
            t.update({"forward_velocity": 0.0, "forward_velocity_capped": b["b1"]})
        if air:
            t["feet_air_time"] = air
        return t

    name = r["name"]
    if name == "r1":
        table = r1()
    elif name in ("r1-capped", "r1-swing"):
        table = {**r1(), "forward_velocity": 0.0, "forward_velocity_capped": r["r1_forward_velocity"]}
        if name == "r1-swing":
            table["feet_air_time"] = 5.0
    elif name == "r2":
        table = {"forward_velocity": r["k1"], "lateral_velocity": -r["k2"], "vertical_velocity": -r["k3"],
                 "forward_position_sq": -r["k4"], "lateral_position_sq": -r["k5"], "height_sq": -r["k6"],
                 "alive": r["k7"], "prev_action_effort": -r["k8"], "height_error": -r["k9"]}
    elif name == "r3":
        table = r3(r, r["r3_speed_capped"], r["r3_feet_air_time"])
    elif name == "r3-uncapped":
        table = r3(r, False, 0.0)
    elif name == "r3-untuned":
        table = r3(R3_UNTUNED, False, 0.0)
    else:
        raise MigrationError(f"unknown format-1 reward {name!r}")
    for term, scale in r["extra_scales"].items():
        table[term] = float(scale)
    return [(t, float(s)) for t, s in table.items()]


FORMAT1_NAMES = {"r1": "r1", "r1-capped": "r1", "r1-swing": "default", "r2": "r2", "r3-uncapped": "r3",
                 "r3-untuned": "r3"}


def migrate_reward(r: Dict[str, Any], rewards: Dict[str, Dict[str, float]], term_order) -> Tuple[Dict[str, Any], str]:
    """(format-2 reward section, a note when it sums its terms in another order than format 1 did)."""
    for name, value in (("touchdown_height", 0.001), ("min_air_time", 0.05)):
        if r[name] != value:
            raise MigrationError(f"reward.{name} {r[name]} (format 2 has it fixed at {value})")
    table = format1_table(r)
    nonzero = {t: s for t, s in table if s != 0.0}
    if "step_length" in nonzero:
        raise MigrationError("the step_length reward term (removed)")
    mapped = FORMAT1_NAMES.get(r["name"]) or ("r3-tuned" if r["r3_speed_capped"] and r["r3_feet_air_time"] == 10.0
                                              else "r3")

    def scales_for(base):
        ref = rewards[base]
        changed = {t: s for t, s in nonzero.items() if ref.get(t, 0.0) != s}
        changed.update({t: 0.0 for t, s in ref.items() if s != 0.0 and t not in nonzero})
        return changed

    best = mapped
    order = [t for t, _ in table if t in nonzero]
    note = "" if order == [t for t in term_order if t in nonzero] else (
        f"format 1 summed its reward terms in another order ({', '.join(order)}): its runs differ from this "
        "config's in float rounding")
    return {"name": best, "scales": scales_for(best), "forward_speed_cap": r["forward_speed_cap"],
            "air_time_target": r["air_time_target"]}, note


def migrate_config(saved: Dict[str, Any], defaults2: Dict[str, Any], rewards, term_order) -> Tuple[Dict[str, Any], str]:
    """(the format-2 config dict of a format-1 one, a note) or MigrationError naming the removed
    lever. `defaults2`: format 2's `to_dict(Config())`; `rewards`, `term_order`: its REWARDS and
    TERM_NAMES."""
    c = read_format1(saved)
    e, a, x, t, rz = c["env"], c["agent"], c["exploration"], c["train"], c["randomize"]
    refusals = [what for what, bad in (
        ("corner-sphere feet (env.foot_contacts spheres)", e["foot_contacts"] != "box"),
        ("solver settings other than the model's", (e["solver_iterations"], e["solver_ls_iterations"]) != (3, 6)),
        ("a randomized reset other than MathWorks'", (e["reset_foot_offset"], e["reset_velocity_prob"],
                                                      e["reset_forward_speed"], e["reset_lateral_speed"])
         != (0.05, 0.5, 0.05, 0.025)),
        ("different roll, pitch and yaw bounds", not e["max_roll"] == e["max_pitch"] == e["max_yaw"]),
        ("the critic's layer norm", a["critic_layer_norm"]),
        ("the Huber critic loss", a["critic_huber_delta"] != 0),
        ("exploring with the averaged actor", a["act_with_average"]),
        ("different final-layer inits", a["actor_final_init"] != a["critic_final_init"]),
        ("Gaussian action noise", x["noise"] == "gaussian"),
        ("a decaying action noise", x["sigma_decay"] != 0 or x["sigma_min"] != 0),
        ("train.eval_seed other than 1000", t["eval_seed"] != 1000)) if bad]
    if refusals:
        raise MigrationError(", ".join(refusals))
    reward, note = migrate_reward(c["reward"], rewards, term_order)
    model = e["model_path"]
    env = {k: v for k, v in e.items() if k in defaults2["env"]}
    env.update(model_path="models/biped.xml" if Path(model).name == "biped.xml" else model, max_tilt=e["max_roll"])
    budget = t["total_steps"]
    d_agent, d_train = defaults2["agent"], defaults2["train"]
    agent = {k: v for k, v in a.items() if k in d_agent}
    agent.update(final_init=a["actor_final_init"], **c["algos"]["td3"], **c["algos"]["td3c51"])
    bound_acts = a["algo"] != "td3c51" and bool(a["critic_target_range"]) and a["critic_target_range_from"] < budget
    if not bound_acts:  # a bound that never acted: today's default where it does not act within the budget either
        default_idle = d_agent["critic_target_range_from"] >= budget or a["algo"] == "td3c51"
        agent.update(critic_target_range=list(d_agent["critic_target_range"]) if default_idle else [],
                     critic_target_range_from=d_agent["critic_target_range_from"])
    train = {k: v for k, v in t.items() if k in d_train}
    if not (t["lr_anneal_to"] < 1.0 and t["lr_anneal_start"] < budget):  # an annealing that never acted
        default_idle = d_train["lr_anneal_start"] >= budget
        train.update(lr_anneal_to=d_train["lr_anneal_to"] if default_idle else 1.0,
                     lr_anneal_start=d_train["lr_anneal_start"], lr_anneal_steps=d_train["lr_anneal_steps"])
    stds = {k: rz[f"{k}_std"] for k in NOISE_KINDS if rz["enabled"] and rz[k] and rz[f"{k}_std"] > 0}
    exploration = {k: v for k, v in x.items() if k in defaults2["exploration"]}
    return {"format": 2, "env": env, "reward": reward,
            "randomize": {"stds": stds, "min_scale": rz["min_scale"], "max_scale": rz["max_scale"]},
            "agent": agent, "exploration": exploration, "train": train}, note


def same_runs(a: Dict[str, Any], b: Dict[str, Any]) -> bool:
    """Whether two format-2 key dicts (`store.key_data`) compute the same runs: equal but for a TD
    target bound or a learning-rate annealing that acts in neither within the budget."""
    def idle(d):
        d = copy.deepcopy(d)
        budget, agent, train = d["train"]["total_steps"], d["agent"], d["train"]
        if agent["algo"] == "td3c51" or not agent["critic_target_range"] or agent["critic_target_range_from"] >= budget:
            agent.update(critic_target_range=[], critic_target_range_from=0)
        if train["lr_anneal_to"] >= 1.0 or train["lr_anneal_start"] >= budget:
            train.update(lr_anneal_to=1.0, lr_anneal_start=0, lr_anneal_steps=1)
        return d

    return idle(a) == idle(b)


# the store -------------------------------------------------------------------------------------
def _checkpoint_configs(arm_dir: Path):
    """Every checkpoint's saved config file under a stored arm."""
    return sorted(arm_dir.glob("s*-*/**/config/metadata"))


def migrate_store(root: Path, dry_run: bool = False, say=print) -> Dict[str, List[str]]:
    """Migrate `<root>/store/`; returns {"moved": [...], "kept": [...]}."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from bipedjax.config import Config
    from bipedjax.config.io import from_dict, to_dict
    from bipedjax.config.reward import REWARDS, TERM_NAMES
    from bipedjax.experiments.builtin import EXPERIMENTS
    from bipedjax.experiments.spec import arm_config
    from bipedjax.experiments.store import arm_key, key_data

    defaults2 = to_dict(Config())
    builtin = [arm_config(exp, arm) for exp in EXPERIMENTS.values() for arm in exp.arms]
    store = Path(root) / "store"
    done: Dict[str, List[str]] = {"moved": [], "kept": []}
    for arm_dir in sorted(p for p in store.glob("*") if (p / "config.json").is_file()):
        saved = json.loads((arm_dir / "config.json").read_text())
        if saved.get("format") == 2:
            continue
        try:
            new, note = migrate_config(saved, defaults2, REWARDS, TERM_NAMES)
            config = from_dict(new).validate()
            twin = next((c for c in builtin if same_runs(key_data(c), key_data(config))), None)
            if twin is not None:  # a built-in arm's runs: its config, with the arm's own budget-free fields
                config = twin
        except (MigrationError, ValueError) as err:
            done["kept"].append(f"{arm_dir.name}: {err}")
            say(f"kept {arm_dir.name} in format 1: {err}")
            continue
        target = store / arm_key(config)
        if target.exists():
            done["kept"].append(f"{arm_dir.name}: its format-2 key {target.name} is taken")
            say(f"kept {arm_dir.name}: its format-2 key {target.name} exists already")
            continue
        say(f"{arm_dir.name} -> {target.name}" + (f" ({note})" if note else ""))
        done["moved"].append(f"{arm_dir.name} -> {target.name}")
        if dry_run:
            continue
        for path in _checkpoint_configs(arm_dir):  # each run's own config (seed, run directory)
            one, _ = migrate_config(json.loads(path.read_text()), defaults2, REWARDS, TERM_NAMES)
            if twin is not None:
                one["agent"].update({k: to_dict(twin)["agent"][k] for k in ("critic_target_range",
                                                                             "critic_target_range_from")})
                one["train"].update({k: to_dict(twin)["train"][k] for k in ("lr_anneal_to", "lr_anneal_start",
                                                                             "lr_anneal_steps")})
            for name in ("ckpt_dir", "resume"):
                if one["train"].get(name):
                    one["train"][name] = one["train"][name].replace(str(arm_dir), str(target)).replace(
                        f"/{arm_dir.name}/", f"/{target.name}/")
            path.write_text(json.dumps(one))
        (arm_dir / "config.json").write_text(json.dumps(to_dict(config), indent=2) + "\n")
        shutil.move(str(arm_dir), str(target))
    return done


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("root", type=Path, help="the experiments root (its store/ is migrated)")
    p.add_argument("--dry-run", action="store_true", help="say what would move, change nothing")
    args = p.parse_args(argv)
    if not (args.root / "store").is_dir():
        print(f"migrate_store.py: no store at {args.root / 'store'}", file=sys.stderr)
        return 1
    done = migrate_store(args.root, args.dry_run)
    print(f"{len(done['moved'])} arm(s) {'to migrate' if args.dry_run else 'migrated'}, {len(done['kept'])} kept "
          "in format 1")
    return 0


if __name__ == "__main__":
    sys.exit(main())

