"""MkDocs hooks of the ucat-twin documentation: content generated from the code at build time, and
the check that no page quotes a number that no generated file holds.

A page asks for generated content with a marker line ``<!-- generated: NAME [ARG] -->``; the hook
replaces it by Markdown built from the code (see ``GENERATORS``). Generated result files
(``renders/*.md``) are included the same way (``<!-- generated: include renders/rms_table.md -->``,
their links kept working; a plain ``--8<-- "renders/rms_table.md"`` snippet works too, for a file
without relative links); the figures, CSV and JSON files of ``renders/`` are published with the
site under the same paths.

Number provenance (``unsourced_numbers``): every number written in a page's own Markdown must be
held by a generated file that the page includes, links or names (``renders/**/*.md|json|csv``,
written by ``report``, ``bench --markdown``, ``sensitivity`` or a campaign's ``--report``), so a
reader can find where it comes from, or by a parameter of the code. Not counted as quoted numbers
(the exemption rule, kept small on purpose):

1. code: fenced code blocks and inline code spans (commands, CLI examples, file and key names);
2. what is not prose: HTML comments (the markers), snippet include lines, link and image targets;
3. references: the numbers after Eq./Eqs., Table, Fig./Figs., Section/Sec., Chapter (with their
   lists and ranges: "Eqs. 35-39", "Figs. 6-11"), and ordered-list and heading numbers;
4. small integers 0-10 (counts and fin numbers: "the paper's 1..4"), and years 1950-2049 (citations);
5. versions: a number after Python, MuJoCo, NumPy, numba, MkDocs, Material or "version";
6. parameters of the code: a number equal to a field default of ``ucat_twin.core.params`` (the one
   home of every physical parameter), to a numeric upper-case constant of the modules that hold the
   input bounds (``CODE_CONSTANT_MODULES``), or to a scene's start limits
   (``ucat_twin.plant.scene.scene_limits``), rounded to the digits quoted;
7. ``EXEMPT_PHRASES`` below, a short list of bibliographic phrases.
"""
from __future__ import annotations

import ast
import dataclasses
import logging
import math
import re
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ucat_twin"
RENDERS = ROOT / "renders"
log = logging.getLogger("mkdocs.hooks.ucat_twin")

LAYERS = ("core", "plant", "control", "sim", "viz", "report", "campaign", "envs", "app")
"""The package's layers, bottom up (tests/test_layers.py holds the import rules)."""

LAYER_ROLE = {
    "core": "parameters, frames, kinematics, types, errors, packed kernel rows: what every layer shares",
    "plant": "the MuJoCo robot: model, twin, its per-tick kernels, scene, sensors, test rigs",
    "control": "the paper's Fig. 4 without MuJoCo: guidance, control laws, allocation, filters, detector",
    "sim": "where plant and control meet: scenarios, the lockstep engine, run logs, metrics, run folders",
    "viz": "renders, the viewer and their overlays: they consume a simulation, never change its numbers",
    "report": "figures, tables and the paper's findings, read from finished run folders only",
    "campaign": "many varied runs: design, Dask driver, SQLite store, robustness maps",
    "envs": "the Gymnasium environments: the tracking task for an agent, single and vectorised on the engine",
    "app": "the command line, the benchmark, identification and sensitivity studies",
}


# ------------------------------------------------------------------------------ number provenance

NUMBER = re.compile(r"(?<![\w.])(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?(?=x\b|[^\w]|$)")
"""A number as prose writes it: 0.151, 1,000, 1e-9, 1.65x (not a part of a word, a path or a name);
its sign is not part of it (a range 2.8-6.0 is two numbers)."""

_FENCE = re.compile(r"^(```+|~~~+).*?^\1[ \t]*$", re.M | re.S)
_INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_SNIPPET = re.compile(r"^\s*-{1,}8<-{1,}.*$", re.M)
_LINK_TARGET = re.compile(r"\]\([^)]*\)|^\s*\[[^\]]+\]:\s*\S+.*$", re.M)
_REFERENCE = re.compile(
    r"\b(?:Eqs?\.|Equations?|Tables?|Figs?\.|Figures?|Sections?|Secs?\.|Chapters?|Ch\.)\s*"
    r"\d+(?:\.\d+)*(?:\s*(?:-|--|–|,|and|to|or)\s*\d+(?:\.\d+)*)*")
_LIST_OR_HEADING = re.compile(r"^(?:\s*\d+\.(?=\s)|#+\s+\d+(?:\.\d+)*\.?)", re.M)
_VERSION = re.compile(r"\b(?:Python|MuJoCo|NumPy|numpy|numba|MkDocs|Material|version)\s+\d+(?:\.\d+)*\+?")
EXEMPT_PHRASES = ("Ocean Engineering 285",)
"""Bibliographic phrases whose numbers are not measurements (the paper's journal volume)."""


def _strip_exempt(text: str) -> str:
    for phrase in EXEMPT_PHRASES:
        text = text.replace(phrase, " ")
    for pattern in (_FENCE, _COMMENT, _INLINE_CODE, _SNIPPET, _LINK_TARGET, _REFERENCE, _LIST_OR_HEADING,
                    _VERSION):
        text = pattern.sub(" ", text)
    return text


def _value(token: str) -> float | None:
    try:
        return float(token.replace(",", "").lstrip("+"))
    except ValueError:
        return None


def quoted_numbers(text: str) -> list[str]:
    """The numbers a Markdown text quotes, after the exemptions 1-3, 5 and 7 of the module's rule."""
    return [m.group(0) for m in NUMBER.finditer(_strip_exempt(text))]


def numbers_in(text: str) -> set[float]:
    """Every number in a generated file's text, any format (0.151, 1e-09, 2.3e+01), a thousands
    group (1,000) read both as one number and as its pieces (a CSV row's "0.151,0.026")."""
    out = set()
    for pattern in (_PLAIN, _THOUSANDS):
        for m in pattern.finditer(text):
            v = _value(m.group(0))
            if v is not None:
                out.add(abs(v))
    return out


_PLAIN = re.compile(r"\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_THOUSANDS = re.compile(r"\d{1,3}(?:,\d{3})+(?:\.\d+)?")


_RENDERS_PATH = re.compile(r"\brenders/[\w./-]*")


def sources_of(text: str, root: Path = ROOT) -> list[Path]:
    """The generated files a page draws on: every ``renders/...`` path it includes, links or names
    (a folder stands for the files under it)."""
    out: list[Path] = []
    for m in _RENDERS_PATH.finditer(text):
        p = (root / m.group(0).rstrip(".")).resolve()
        if (root / "renders").resolve() not in [p, *p.parents]:
            continue
        files = sorted(p.rglob("*")) if p.is_dir() else [p]
        out += [f for f in files if f.suffix in (".md", ".json", ".csv") and f.is_file() and f not in out]
    return out


@lru_cache(maxsize=64)
def _numbers_of_file(path: Path) -> frozenset[float]:
    return frozenset(numbers_in(path.read_text(errors="replace")))


def generated_numbers(text: str, root: Path = ROOT) -> frozenset[float]:
    """The numbers held by the generated files that ``text`` draws on (:func:`sources_of`)."""
    out: set[float] = set()
    for p in sources_of(text, root):
        out |= _numbers_of_file(p)
    return frozenset(out)


@lru_cache(maxsize=1)
def code_parameters() -> tuple[float, ...]:
    """Every numeric field default of the dataclasses in ucat_twin.core.params (tuples flattened),
    the numeric constants of CODE_CONSTANT_MODULES and the scenes' start limits."""
    from ucat_twin.core import params

    import importlib

    from ucat_twin.core.constants import SCENE_KINDS
    from ucat_twin.plant.scene import scene_limits

    def number(x) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    out: list[float] = []
    for obj in vars(params).values():
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == params.__name__:
            for f in dataclasses.fields(obj):
                v = f.default
                for x in (v if isinstance(v, tuple) else (v,)):
                    if number(x):
                        out.append(abs(float(x)))
    for name in CODE_CONSTANT_MODULES:
        for key, x in vars(importlib.import_module(name)).items():
            if key.isupper() and not key.startswith("_") and number(x):
                out.append(abs(float(x)))
    for kind in SCENE_KINDS:
        out.extend(abs(float(x)) for x in scene_limits(kind))
    return tuple(out)


CODE_CONSTANT_MODULES = ("ucat_twin.core.constants", "ucat_twin.core.inputs", "ucat_twin.campaign.spec")
"""Modules whose numeric upper-case constants a page may quote (rule 6): the bounds of the CLI's,
the scenarios' and the campaigns' inputs, each defined once there."""


def _decimals(token: str) -> int:
    t = token.replace(",", "")
    return len(t.split(".", 1)[1]) if "." in t and "e" not in t.lower() else 0


def is_sourced(token: str, generated: frozenset[float] | set[float], parameters: tuple[float, ...] = ()) -> bool:
    """Whether a quoted number is exempt (rule 4), held by a generated file or a code parameter (rule 6)."""
    v = _value(token)
    if v is None:
        return True
    v = abs(v)
    if v == int(v) and "." not in token and "e" not in token.lower() and (v <= 10 or 1950 <= v <= 2049):
        return True
    if v in generated:
        return True
    d = _decimals(token)
    return any(round(p, d) == v for p in parameters)


def unsourced_numbers(text: str, generated=None, parameters=None) -> list[str]:
    """The numbers a page quotes that neither a generated file it draws on (``generated``, by default
    :func:`generated_numbers` of the page) nor a code parameter holds (should be none)."""
    generated = generated_numbers(text) if generated is None else generated
    parameters = code_parameters() if parameters is None else parameters
    return [t for t in quoted_numbers(text) if not is_sourced(t, generated, parameters)]


# ------------------------------------------------------------------------------ generators

def _md_cell(text) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return "-" if v is None else str(v).lower()
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, str):
        return f'`"{v}"`'
    return str(v)


def _attribute_docs(cls) -> dict[str, str]:
    """The docstring written under each field of a dataclass (``x: float = 1.0`` then a string)."""
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body
    out = {}
    for a, b in zip(body, body[1:]):
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            out[a.target.id] = inspect.cleandoc(b.value.value)
    return out


def _toml_value(v) -> str:
    """A default as it is written in a scenario file (TOML)."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        s = f"{v:.6g}"
        return s if any(c in s for c in ".eni") else s + ".0"  # a float stays a float in TOML
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return str(v)


def _section_and_name(key: str) -> tuple[str, str]:
    """("[controller.pid]", "kp") from "controller.pid.kp"; ("[[faults]]", "fin") from "faults[].fin"."""
    if key.startswith("faults[]."):
        return "[[faults]]", key[len("faults[]."):]
    if "." in key:
        table, name = key.rsplit(".", 1)
        return f"[{table}]", name
    return "", key


def scenario_field_records() -> list[tuple[str, str, str, str, str]]:
    """(key, unit, default, allowed, meaning) of every key a scenario file may hold, as the page
    shows them, from the loader's own ``scenario_fields()``; the key is written ``[table] name``."""
    from ucat_twin.sim.scenario import scenario_fields

    out = []
    for f in scenario_fields():
        section, name = _section_and_name(f.key)
        out.append((f"{section} {name}".strip(), f.unit or "-",
                    "-" if f.default is None else f"`{_toml_value(f.default)}`", f.allowed, f.doc))
    return out


def scenario_field_row(key: str) -> str:
    """The documented row of one scenario key, ``[table] name`` (for the tests that hold it to
    the loader's limits)."""
    rows = [r for r in scenario_field_records() if r[0] == key]
    if len(rows) != 1:
        raise KeyError(f"scenario key {key!r}: {len(rows)} documented rows")
    return " | ".join(_md_cell(x) for x in rows[0])


def gen_scenario_fields(_arg=None) -> str:
    """The scenario format: one table per section, one row per key the loader accepts."""
    head_row = ["| field | unit | default | allowed | meaning |", "|---|---|---|---|---|"]
    out, section = [], None
    for key, unit, default, allowed, doc in scenario_field_records():
        head, _, name = key.rpartition(" ")
        if head != section:
            section = head
            out += ["", f"**{f'`{head}`' if head else 'top level'}**", "", *head_row]
        out.append(f"| `{name}` | {_md_cell(unit)} | {_md_cell(default)} | {_md_cell(allowed)} | {_md_cell(doc)} |")
    return "\n".join(out).strip("\n")


SCENARIO_MISTAKES = (
    {"controller": {"alocation": "heaviside"}},
    {"duration": True},
    {"render": {"width": 540.0}},
    {"faults": [{"fin": "FR", "kind": "dead", "time": 200.0}], "duration": 104.72},
)
"""Mistakes whose real one-line errors the scenario page shows (each must be refused)."""


def gen_scenario_errors(_arg=None) -> str:
    """The loader's own messages for a few mistakes (so the page cannot show a message it no longer gives)."""
    from ucat_twin.core.errors import ConfigError
    from ucat_twin.sim.scenario import scenario_from_dict

    lines = []
    for data in SCENARIO_MISTAKES:
        try:
            scenario_from_dict({"name": "x", **data}, source="scenarios/x.toml")
        except ConfigError as err:
            lines.append(str(err))
        else:
            raise ValueError(f"the scenario loader accepted {data!r}; the docs show it as a mistake")
    return "```text\n" + "\n".join(lines) + "\n```"


def gen_scenario_list(_arg=None) -> str:
    """The shipped scenarios (scenarios/*.toml): name, plant, controller, faults, description."""
    from ucat_twin.sim import scenario as sm

    rows = ["| scenario | plant | controller | faults | description |", "|---|---|---|---|---|"]
    for path, name, desc in sm.list_scenarios():
        s = sm.load_scenario(path)
        faults = ", ".join(f"{f.fin} {f.kind} at {f.time:g} s" for f in s.faults) or "none"
        rows.append(f"| `{name}` | `{s.model.parameters}` | `{s.controller.type}` | {faults} | {_md_cell(desc)} |")
    return "\n".join(rows)


def gen_campaign_axes(_arg=None) -> str:
    """Every axis a campaign file may vary, from ucat_twin.campaign.spec.AXES."""
    from ucat_twin.campaign.spec import AXES

    rows = ["| axis | unit | allowed | what it sets |", "|---|---|---|---|"]
    for a in AXES.values():
        rows.append(f"| `{a.name}` | {a.unit or '-'} | {_md_cell(a.allowed())} | {_md_cell(a.doc)} |")
    return "\n".join(rows)


def gen_cli(_arg=None) -> str:
    """Every command's ``--help``, from the CLI's own parser (ucat_twin.app.cli.build_parser)."""
    import argparse
    import os

    from ucat_twin.app.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        for name, cmd in sub.choices.items():
            out += [f"### `ucat-twin {name}`", "", "```text", cmd.format_help().rstrip(), "```", ""]
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(out)


def gen_parameter_sets(_arg=None) -> str:
    """The plant parameter sets side by side: nominal value, unit, the derived set's range and reason."""
    from ucat_twin.core import paramsets as ps

    sets = {n: ps.parameter_set(n) for n in ps.PARAMETER_SETS}
    names = list(sets)
    first = sets[ps.DEFAULT_SET]
    head = " | ".join(f"`{n}`" for n in names)
    rows = [f"| value | unit | {head} | `{ps.DEFAULT_SET}` range | why it is uncertain |",
            "|---|---|" + "---:|" * len(names) + "---|---|"]
    for key, u in first.uncertain.items():
        vals = " | ".join(f"{sets[n].values[key]:.4g}" for n in names)
        rows.append(f"| `{key}` | {u.unit} | {vals} | {u.low:.4g} - {u.high:.4g} | {_md_cell(u.reason)} |")
    out = ["\n".join(rows), ""]
    for n, s in sets.items():
        out.append(f"**`{n}`**: {_md_cell(s.description)}.\n")
        out.append("| part | source |\n|---|---|")
        out.extend(f"| `{k}` | {_md_cell(v)} |" for k, v in s.sources.items())
        out.append("")
    from ucat_twin.plant.mjcf import effective_moment_arms

    out.append("Effective moment arms of the thrust at the hinge points (`plant.mjcf.effective_moment_arms`) "
               "against Eq. 5's (`core.params.AllocationParams`):\n")
    from ucat_twin.core.params import AllocationParams

    a = AllocationParams()
    out.append("| arm (m) | Eq. 5 | " + " | ".join(f"`{n}`" for n in names) + " |")
    out.append("|---|---:|" + "---:|" * len(names))
    arms = {n: effective_moment_arms(s.fin) for n, s in sets.items()}
    for label, attr, paper in (("roll M_Phi", "m_phi", a.m_phi), ("pitch M_theta", "m_theta", a.m_theta),
                               ("yaw M_psi", "m_psi", a.m_psi)):
        out.append(f"| {label} | {paper:.3f} | " + " | ".join(f"{getattr(arms[n], attr):.3f}" for n in names) + " |")
    return "\n".join(out)


def gen_routh(_arg=None) -> str:
    """Per plant and PID axis: the loop's inertia and the linear damping Routh asks of the plant."""
    from ucat_twin.app.identify import AXES, effective_inertia
    from ucat_twin.core import paramsets as ps
    from ucat_twin.core.params import PIDGains

    g = PIDGains()
    axes = [a for a in AXES if g.kp[AXES[a]] > 0]
    rows = ["| plant | " + " | ".join(f"{a}: m, needs d >" for a in axes) + " |",
            "|---|" + "---|" * len(axes)]
    for name in ps.PARAMETER_SETS:
        hull = ps.parameter_set(name).hull
        cells = []
        for a in axes:
            i = AXES[a]
            m = effective_inertia(a, hull)
            cells.append(f"{m:.3g}, {m * g.ki[i] / g.kp[i] - g.kd[i]:.3g}")
        rows.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def gen_params(_arg=None) -> str:
    """Every parameter of ucat_twin.core.params: class, field, value, and its docstring (unit and source)."""
    from ucat_twin.core import params

    out = []
    for name, cls in vars(params).items():
        if not (isinstance(cls, type) and dataclasses.is_dataclass(cls) and cls.__module__ == params.__name__):
            continue
        docs = _attribute_docs(cls)
        doc = (cls.__doc__ or "").strip()
        doc = "" if doc.startswith(f"{name}(") else doc.split("\n\n")[0]  # not the dataclass's own signature
        out.append(f"**`{name}`**" + (f": {_md_cell(doc)}" if doc else "") + "\n")
        out.append("| field | value | unit, meaning (source) |\n|---|---|---|")
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
            out.append(f"| `{f.name}` | {_md_cell(_fmt(default))} | {_md_cell(docs.get(f.name, ''))} |")
        out.append("")
    return "\n".join(out)


def _layer_rules() -> dict[str, list[str]]:
    """tests/test_layers.py's ALLOWED table, read with ast (the test is the one home of the rules)."""
    tree = ast.parse((ROOT / "tests" / "test_layers.py").read_text())
    for node in ast.walk(tree):
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
        if isinstance(target, ast.Name) and target.id == "ALLOWED" and isinstance(node.value, ast.Dict):
            out = {}
            for k, v in zip(node.value.keys, node.value.values):
                out[k.value] = sorted(e.value for e in v.elts) if isinstance(v, ast.Set) else []
            return out
    raise RuntimeError("tests/test_layers.py has no ALLOWED table")


def _modules(layer: str) -> list[tuple[str, str]]:
    out = []
    for p in sorted((PKG / layer).rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        doc = ast.get_docstring(ast.parse(p.read_text())) or ""
        out.append((".".join(parts), doc.strip().split("\n\n")[0]))
    return out


def gen_layers(_arg=None) -> str:
    """The import rules of every layer, from tests/test_layers.py."""
    rules = _layer_rules()
    rows = ["| layer | what lives there | may import | imported by |", "|---|---|---|---|"]
    for layer in LAYERS:
        below = ", ".join(f"`{x}`" for x in sorted(rules.get(layer, []), key=LAYERS.index)) or "nothing"
        above = ", ".join(f"`{x}`" for x in LAYERS if layer in rules.get(x, [])) or "nothing"
        rows.append(f"| [`{layer}`]({layer}.md) | {LAYER_ROLE[layer]} | {below} | {above} |")
    return "\n".join(rows)


def gen_layer(layer: str) -> str:
    """One layer's page body: its import rule and its modules with the first paragraph of their docstrings."""
    if layer not in LAYERS:
        raise ValueError(f"unknown layer {layer!r}")
    rules = _layer_rules()
    below = ", ".join(f"`{x}`" for x in sorted(rules.get(layer, []), key=LAYERS.index)) or "no other layer"
    above = ", ".join(f"`{x}`" for x in LAYERS if layer in rules.get(x, [])) or "no layer"
    out = [f"**Role.** {LAYER_ROLE[layer]}.", "",
           f"**May import:** {below} (and itself). **Imported by:** {above}. "
           "`tests/test_layers.py` checks every import of the package against this rule.", "",
           "| module | what it holds |", "|---|---|"]
    for mod, doc in _modules(layer):
        out.append(f"| [`{mod}`][{mod}] | {_md_cell(doc)} |")
    return "\n".join(out)


def gen_api(layer: str) -> str:
    """The API reference of one layer: mkdocstrings renders every module from its docstrings."""
    if layer not in LAYERS:
        raise ValueError(f"unknown layer {layer!r}")
    return "\n\n".join(f"::: {mod}" for mod, _ in _modules(layer))


_MD_LINK = re.compile(r"(!?\[[^\]]*\]\()([^)\s]+)(\))")
_HEADING = re.compile(r"^(#{1,6})(?=\s)", re.M)


def gen_include(path: str, page_uri: str = "index.md") -> str:
    """A generated file of renders/ (a table, a summary, the bench output) as part of the page: its
    headings moved two levels down, its relative links and images pointed at the published renders/."""
    src = (ROOT / path).resolve()
    if RENDERS.resolve() not in src.parents or src.suffix != ".md":
        raise ValueError(f"include {path!r}: only Markdown files under renders/ are included")
    if not src.is_file():
        raise FileNotFoundError(f"include {path!r}: no such generated file (run the command that writes it)")
    text = src.read_text()
    up = "../" * page_uri.count("/")
    base = src.parent.relative_to(ROOT.resolve()).as_posix()

    def link(m):
        target = m.group(2)
        if re.match(r"[a-z]+:|/|#", target):
            return m.group(0)
        return f"{m.group(1)}{up}{base}/{target}{m.group(3)}"

    text = _MD_LINK.sub(link, text)
    text = _HEADING.sub(lambda m: "#" * min(6, len(m.group(1)) + 2), text)
    return text


GENERATORS = {
    "scenario-fields": gen_scenario_fields,
    "scenario-list": gen_scenario_list,
    "scenario-errors": gen_scenario_errors,
    "parameter-sets": gen_parameter_sets,
    "campaign-axes": gen_campaign_axes,
    "cli": gen_cli,
    "params": gen_params,
    "routh": gen_routh,
    "layers": gen_layers,
    "layer": gen_layer,
    "api": gen_api,
    "include": gen_include,
}
MARKER = re.compile(r"^<!-- generated: ([a-z-]+)(?: (\S+))? -->[ \t]*$", re.M)


def expand(markdown: str, page_uri: str = "index.md") -> str:
    """The page with every marker replaced by its generated Markdown."""
    def one(m):
        gen = GENERATORS[m.group(1)]
        if gen is gen_include:
            return gen_include(m.group(2), page_uri)
        return gen(m.group(2))

    return MARKER.sub(one, markdown)


# ------------------------------------------------------------------------------ the MkDocs events

def on_config(config, **_):
    _numbers_of_file.cache_clear()
    snippets = config["mdx_configs"].get("pymdownx.snippets")
    if snippets is not None:  # includes resolve from the repository, wherever mkdocs runs
        snippets["base_path"] = [str(ROOT)]
    return config


def on_files(files, config, **_):
    """Publish the figures and data files of renders/ with the site, under renders/."""
    from mkdocs.structure.files import File

    for p in sorted(RENDERS.rglob("*")):
        if p.is_file() and p.suffix in (".png", ".csv", ".json", ".mp4"):
            uri = p.relative_to(ROOT).as_posix()
            if files.get_file_from_path(uri) is None:
                files.append(File(uri, str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


def on_page_markdown(markdown, page, **_):
    bad = unsourced_numbers(markdown)
    if bad:
        log.warning("%s quotes numbers that no generated file holds: %s (include a generated file instead)",
                    page.file.src_uri, ", ".join(sorted(set(bad))))
    unknown = sorted({m.group(1) for m in MARKER.finditer(markdown)} - set(GENERATORS))
    if unknown:
        log.warning("%s: unknown generated block(s) %s", page.file.src_uri, ", ".join(unknown))
        return markdown
    return expand(markdown, page.file.src_uri)


_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|attr|meth|data|exc|obj|const):<code>~?([^<]*?)</code>")


def _role_text(m) -> str:
    text = m.group(1)
    if "&lt;" in text and text.endswith("&gt;"):  # :func:`title <target>`
        text = text.split("&lt;", 1)[0].rstrip()
    return f"<code>{text}</code>"


def on_page_content(html, page, **_):
    """The docstrings use Sphinx roles (:func:`name`); show them as code, as Sphinx would."""
    return _ROLE.sub(_role_text, html)
