"""Render ``docs/configuration.md`` from the config schemas and the YAML under ``conf/``.

Meanings, units, valid ranges and sources come from each field's :func:`quadrl.schema.doc`;
defaults and the effect of each group option come from composing ``conf/`` with Hydra, so
the page shows what ``scripts/train.py`` and ``scripts/eval.py`` really use.
``python scripts/config_docs.py`` writes the page; ``--check`` fails when it is stale.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from quadrl.config import TrainConfig
from quadrl.evaluation.config import EvalAppConfig, register_eval_configs
from quadrl.evaluation.scenarios import SCENARIO_DOCS
from quadrl.export.config import ExportConfig
from quadrl.schema import FieldDoc, field_doc

SHARED_EVAL_SECTIONS = ("env", "sas")
"""Sections of the eval config that are the training config's own classes (documented once,
in the training part)."""


@dataclass(frozen=True)
class Leaf:
    """One documented key: its dotted name, its schema doc and its section."""

    key: str
    doc: FieldDoc | None
    section: str
    section_doc: str


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def leaves(cls: type, prefix: str = "") -> Iterator[Leaf]:
    """Every leaf key of a schema, depth first in declaration order."""
    hints = typing.get_type_hints(cls)
    first = (cls.__doc__ or "").strip().split("\n\n")[0]
    section_doc = " ".join(first.split()).replace("``", "`")
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        key = f"{prefix}{f.name}"
        if _is_dataclass_type(tp):
            yield from leaves(tp, key + ".")
        else:
            yield Leaf(key, field_doc(f), prefix.rstrip("."), section_doc)


def undocumented(cls: type) -> list[str]:
    """Keys of a schema without a complete :class:`FieldDoc` (help and source)."""
    return [leaf.key for leaf in leaves(cls) if leaf.doc is None or not leaf.doc.help.strip()]


def _flat(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, dict) and node:  # an empty mapping (e.g. env.distributions) is a leaf
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): node}


def _fmt(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|") if text else "-"


STORED_GROUP_DOCS: dict[str, dict[str, str]] = {"scenario": SCENARIO_DOCS}
"""Group options registered in Hydra's ConfigStore instead of a YAML file, with their text."""


class Composer:
    """Composes configs from a ``conf/`` dir (Hydra's compose API, no run dir)."""

    def __init__(self, conf_dir: str | Path) -> None:
        self.conf_dir = Path(conf_dir).resolve()
        register_eval_configs()

    def flat(self, name: str, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
        with initialize_config_dir(config_dir=str(self.conf_dir), version_base="1.3"):
            cfg = compose(name, overrides=list(overrides))
        container = OmegaConf.to_container(cfg, resolve=False)
        return _flat(container)

    def choices(self, name: str) -> dict[str, str]:
        with initialize_config_dir(config_dir=str(self.conf_dir), version_base="1.3"):
            cfg = compose(name, return_hydra_config=True)
        chosen = OmegaConf.to_container(cfg.hydra.runtime.choices)
        assert isinstance(chosen, dict)
        return {str(k): str(v) for k, v in chosen.items() if "/" not in str(k)}

    def options(self, group: str) -> list[str]:
        """The group's YAML files and its ConfigStore entries (the built-in scenarios)."""
        files = {p.stem for p in (self.conf_dir / group).glob("*.yaml")}
        return sorted(files | set(STORED_GROUP_DOCS.get(group, {})))

    def description(self, group: str, option: str) -> str:
        stored = STORED_GROUP_DOCS.get(group, {})
        if option in stored:
            return stored[option]
        lines = []
        for line in (self.conf_dir / group / f"{option}.yaml").read_text().splitlines():
            if not line.startswith("#"):
                break
            if not line.startswith("# @package"):
                lines.append(line.lstrip("#").strip())
        return " ".join(lines)


def _groups_table(c: Composer, name: str, groups: tuple[str, ...]) -> list[str]:
    base = c.flat(name)
    chosen = c.choices(name)
    out = [
        "| group | option | what it is | keys it sets differently from the default |",
        "|---|---|---|---|",
    ]
    for group in groups:
        for option in c.options(group):
            flat = c.flat(name, (f"{group}={option}",))
            diff = [f"`{k}={_fmt(v)}`" for k, v in flat.items() if base.get(k) != v]
            default = " (default)" if chosen.get(group) == option else ""
            out.append(
                f"| `{group}` | `{option}`{default} | {_cell(c.description(group, option))} "
                f"| {', '.join(diff) if diff else '-'} |"
            )
    return out


def _keys_tables(schema: type, defaults: dict[str, Any], skip: tuple[str, ...] = ()) -> list[str]:
    out: list[str] = []
    sections: dict[str, list[Leaf]] = {}
    for leaf in leaves(schema):
        if leaf.key.split(".")[0] in skip and "." in leaf.key:
            continue
        sections.setdefault(leaf.section, []).append(leaf)
    section = None
    for leaf in (x for group in sections.values() for x in group):
        if leaf.section != section:
            section = leaf.section
            title = f"`{section}.*`" if section else "top level"
            out += ["", f"### {title}", ""]
            if leaf.section_doc and section:
                out += [leaf.section_doc, ""]
            out += [
                "| key | meaning | unit | default | valid | source |",
                "|---|---|---|---|---|---|",
            ]
        d = leaf.doc or FieldDoc(help="")
        out.append(
            f"| `{leaf.key}` | {_cell(d.help)} | {_cell(d.unit)} "
            f"| `{_fmt(defaults.get(leaf.key))}` | {_cell(d.valid)} | {_cell(d.source)} |"
        )
    return out


def _python_defaults(schema: type, composed: dict[str, Any]) -> list[str]:
    obj = OmegaConf.to_container(OmegaConf.structured(schema()))
    py = _flat(obj)
    diff = [
        f"`{k}` ({_fmt(py[k])} in Python, {_fmt(v)} composed)"
        for k, v in composed.items()
        if k in py and py[k] != v
    ]
    return diff


HEADER = """\
# Configuration reference

<!-- Generated by `python scripts/config_docs.py` from the schemas (quadrl/config.py,
quadrl/evaluation/config.py, quadrl/evaluation/scenarios.py, quadrl/export/config.py) and
conf/. Do not edit by hand: tests/test_config_docs.py fails when this page is stale or a key
is undocumented. -->

Every key of `scripts/train.py` (`conf/config.yaml`, schema `quadrl.config.TrainConfig`),
`scripts/eval.py` (`conf/eval.yaml`, schema `quadrl.evaluation.config.EvalAppConfig`) and
`scripts/export.py` (schema `quadrl.export.config.ExportConfig`, no YAML). Set a
key on the command line as `key=value` (`env.alpha=2.0`, `model.hidden=128`); choose a group
option as `group=option` (`algo=ppo`, `scenario=robustness_size`). Struct mode is on: a
misspelt key is an error.

Columns: **default** is what the bare command composes (YAML defaults list included);
**valid** is what is checked before any work starts; **source** is where the default comes
from: `Table N`, `Eq. N`, `Sec. N`, `Fig. N` = the paper; `DISC` = Han & Sung (ICML 2019)
and its code (ref. [37]); `decision N` = row N of [deviations.md](deviations.md) (the paper
is silent, inconsistent or wrong there); `quadrl` = an engineering choice with no paper
counterpart. Angles in the config are in degrees (`_deg`), everything else in SI units;
"throttle" is the rotor command a = Omega^2 / Omega_m^2 in [0, 1].
"""


def render(conf_dir: str | Path) -> str:
    """The whole page, deterministic (no dates, no absolute paths)."""
    c = Composer(conf_dir)
    train = c.flat("config")
    evald = c.flat("eval")
    lines = [HEADER.rstrip(), "", "## Training: `scripts/train.py`", "", "### Groups", ""]
    lines += _groups_table(c, "config", ("algo", "sas", "logger", "env"))
    lines += [
        "",
        "`algo=ppo_pd` and `algo=ppo_dwc_pd` select `sas=param_iii` through their defaults "
        "list; an explicit `sas=` on the command line wins. What trains is set by "
        "`algo.loss` and `sas.name` (the run's `variant`), not by `algo.name`.",
    ]
    lines += _keys_tables(TrainConfig, train)
    py = _python_defaults(TrainConfig, train)
    if py:
        lines += [
            "",
            "In Python, `TrainConfig()` has the dataclass defaults; they differ from the "
            "composed ones only in: " + "; ".join(py) + ".",
        ]
    lines += ["", "## Evaluation: `scripts/eval.py`", "", "### Groups", ""]
    lines += _groups_table(c, "eval", ("scenario", "controller", "sas", "env"))
    lines += _keys_tables(EvalAppConfig, evald, skip=SHARED_EVAL_SECTIONS)
    shared_diff = [
        f"`{k}={_fmt(v)}`"
        for k, v in evald.items()
        if k.split(".")[0] in SHARED_EVAL_SECTIONS and train.get(k) != v
    ]
    lines += [
        "",
        "### `sas.*` and `env.*`",
        "",
        "The same keys as in training (tables above). `sas.*` holds the PD gains of "
        "`controller=pd`; a policy keeps the SAS it was trained with. With a checkpoint and "
        "`env_from_checkpoint=true` (the default) the policy flies the airframe it was "
        "trained on and `env.*` is ignored. Otherwise `env.params.*` set the airframe; the "
        "scenario replaces the starts, the target, the episode length, the arm length and "
        "`env.num_envs` (one env per run); `env.alpha`, `env.beta` and "
        "`env.termination_penalty` shape the env's reward, which no metric reads. Eval "
        "defaults that differ from training: "
        + (", ".join(shared_diff) if shared_diff else "none")
        + ".",
    ]
    lines += ["", "## Export: `scripts/export.py`", "", EXPORT_INTRO]
    lines += _keys_tables(ExportConfig, export_defaults())
    lines.append("")
    return "\n".join(lines)


EXPORT_INTRO = (
    "The export script composes its schema alone (no YAML, no groups): "
    "`python scripts/export.py checkpoint=outputs/RUN format=c c_prefix=rollctl`. What each "
    "format holds and how to call it: [spec.md](spec.md)."
)


def export_defaults() -> dict[str, Any]:
    """The export keys' defaults (the schema's: the script composes nothing else)."""
    return {f.name: f.default for f in dataclasses.fields(ExportConfig)}
