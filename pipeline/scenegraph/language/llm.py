"""The LLM mission composer: an OpenAI-compatible chat-completions endpoint (paper, Sec. VI-A).

"Given a natural-language mission l, an externally hosted LLM uses this graph
context and the available local VLA skills to map linguistic references to
graph-supported object categories and relations, resolve implicit task
dependencies, and compose an ordered graph-grounded mission plan" (Alg. 1,
``LLMCompose``).  :class:`LlmComposer` sends a compact text view of the scene
graph (:func:`graph_context`: areas, furniture, objects with category,
colour, area and support, nearby pairs, the left-to-right order seen from
the UAM's start) and the skill list with the plan's JSON schema
(:func:`system_prompt`), then parses the reply (JSON, possibly in a
```json fence), validates it with :mod:`pipeline.scenegraph.language.plan` and audits
its grounding with :func:`~pipeline.scenegraph.language.composer.ground_plan`.  A
malformed, non-executable or ungroundable reply raises
:class:`LlmReplyError`; it is never executed.

Only the standard library talks to the endpoint (``urllib.request``,
``json``) with a timeout; a transport failure or a 5xx answer is retried
once.  The config mapping gives ``base_url`` (e.g. ``http://host:8000/v1``),
``model`` and ``api_key_env`` (the *name* of the environment variable
holding the key, never the key); with no endpoint :attr:`LlmComposer.available`
is False and :meth:`LlmComposer.compose` raises :class:`ComposerUnavailable`.
"""

from __future__ import annotations

import json
import os
import re
import urllib.error
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

from pipeline import constants as C
from pipeline.scenegraph.graph.model import RELATIONS, SceneGraph
from pipeline.scenegraph.language.composer import (
    ComposerUnavailable,
    CompositionError,
    ground_plan,
    plan_for,
)
from pipeline.scenegraph.language.plan import PLAN_SCHEMA, MissionPlan, PlanError
from pipeline.scenegraph.language.resolver import ATTRIBUTES, Query
from pipeline.tasks.skills import SKILL_SPECS

ATTEMPTS = 2  # one try and at most one retry
_FENCE = re.compile(r"```(?:json|JSON)?\s*(.*?)```", re.DOTALL)


class LlmError(CompositionError):
    """The endpoint could not be reached or answered with an HTTP error."""


class LlmReplyError(CompositionError):
    """The reply is not a valid, executable, groundable plan (``reply``: its text)."""

    def __init__(self, message: str, reply: str = "", reason: str = "reply", candidates=()):
        super().__init__(message, reason, tuple(candidates))
        self.reply = reply


@dataclass(frozen=True)
class LlmSettings:
    """Endpoint settings; ``api_key_env`` names the environment variable with the key."""

    base_url: str | None = None
    model: str | None = None
    api_key_env: str | None = None
    timeout_s: float = 60.0
    temperature: float = 0.0
    max_tokens: int = 2000

    def __post_init__(self) -> None:
        for name in ("base_url", "model", "api_key_env"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise CompositionError(f"llm config: {name} must be a non-empty string or null")
        if self.base_url and not self.base_url.startswith(("http://", "https://")):
            raise CompositionError(f"llm config: base_url {self.base_url!r} must be http(s)://")
        if not (isinstance(self.timeout_s, int | float) and self.timeout_s > 0):
            raise CompositionError(f"llm config: timeout_s must be > 0, got {self.timeout_s!r}")

    @classmethod
    def from_mapping(cls, config: Mapping | None) -> LlmSettings:
        config = dict(config or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise CompositionError(f"llm config: unknown keys {unknown} (known: {sorted(known)})")
        return cls(**config)


def graph_context(graph: SceneGraph) -> str:
    """A compact text view of the graph for the prompt (see the module docstring)."""
    lines = ["Areas: " + ", ".join(f"{a.name} ({a.kind})" for a in graph.areas)]
    furniture = [n for n in graph.furniture if n.category not in ("floor", "wall")]
    lines.append("Furniture: " + ", ".join(f"{n.id} ({n.category}, {n.area})" for n in furniture))
    lines.append("Objects:")
    for n in graph.objects:
        where = "held in the gripper" if n.held else f"on {n.support}" if n.support else "free"
        lines.append(f"- {n.id}: {n.colour} {n.category}, area {n.area}, {where}")
    lines.append("Near (horizontal distance within the 'near' threshold):")
    ids = {n.id for n in graph.objects} | {n.id for n in furniture}
    for n in graph.objects:
        near = sorted(t for t in graph.related("near", n.id) if t in ids)
        if near:
            lines.append(f"- {n.id} near {', '.join(near)}")
    lines.append("Left to right as seen from the UAM's start pose (use frame 'start'):")
    for area in graph.areas:
        here = [n for n in graph.objects if n.area == area.name and not n.held]
        if len(here) > 1:
            order = sorted(here, key=lambda n: -graph.start.lateral(n.centre))
            lines.append(f"- {area.name}: {', '.join(n.id for n in order)}")
    return "\n".join(lines)


def _skills_text() -> str:
    out = []
    for s in SKILL_SPECS.values():
        rec = f", into a {s.receptacle_category}" if s.receptacle_category else ""
        held = " (the target starts in the gripper)" if s.target_held else ""
        out.append(
            f"- {s.name}: acts on {'/'.join(s.accepted_targets)}{rec}{held}; "
            f"e.g. {s.templates[0]!r}"
        )
    return "\n".join(out)


def system_prompt() -> str:
    """The fixed instructions: skills, rules, the plan JSON schema and an example."""
    example = plan_for(
        "water_plant",
        Query("bottle", {"colour": "red"}, (("on", "table"),)),
        {"plant_pot": Query("plant_pot")},
        instruction="water the plant with the red bottle",
    )
    return "\n".join(
        [
            "You compose mission plans for an aerial manipulator from a scene graph.",
            "Local VLA skills:",
            _skills_text(),
            "Rules: every execute_vla directly follows a navigate with purpose = its skill and "
            "target = the object it goes to (the receptacle when the target starts held, else "
            "the target); a carried object keeps the same query in every step; a recover "
            "'retreat' may follow an execute_vla. Name objects only by graph queries: category "
            f"(one of {', '.join(C.ASSET_CATEGORIES + C.STATIC_KINDS)}), attributes "
            f"({', '.join(ATTRIBUTES)}), relations [name, target] with names "
            f"{', '.join(RELATIONS)} and a target that is an instance id, a category or a "
            "query. Each query must single out one instance. Never give coordinates, "
            "distances or poses.",
            "Reply with one JSON object only, following this JSON schema:",
            json.dumps(PLAN_SCHEMA, separators=(",", ":")),
            "Example reply:",
            json.dumps(example.to_json(), separators=(",", ":")),
        ]
    )


def extract_json(text: str):
    """The JSON value of a reply: the first ```json fence, else the text, else its {...}."""
    if not isinstance(text, str) or not text.strip():
        raise LlmReplyError("the LLM reply is empty or not text", str(text or ""))
    fenced = _FENCE.search(text)
    body = (fenced.group(1) if fenced else text).strip()
    try:
        return json.loads(body)
    except json.JSONDecodeError as exc:
        first, last = body.find("{"), body.rfind("}")
        if not fenced and 0 <= first < last:
            try:
                return json.loads(body[first : last + 1])
            except json.JSONDecodeError:
                pass
        raise LlmReplyError(
            f"the LLM reply is not valid JSON ({exc.msg} at line {exc.lineno} column "
            f"{exc.colno}); it began {text[:160]!r}",
            text,
        ) from None


def parse_reply(text: str, graph: SceneGraph | None = None) -> MissionPlan:
    """Reply text -> a validated plan, audited on ``graph`` when given; else LlmReplyError."""
    data = extract_json(text)
    try:
        plan = MissionPlan.from_json(data)
    except PlanError as exc:
        raise LlmReplyError(
            f"the LLM reply is not an executable mission plan: {exc}", text
        ) from exc
    if graph is not None:
        try:
            ground_plan(plan, graph)
        except CompositionError as exc:
            raise LlmReplyError(
                f"the LLM plan does not ground in the scene graph: {exc}",
                text,
                exc.reason,
                exc.candidates,
            ) from exc
    return plan


class LlmComposer:
    """Compose plans with an LLM endpoint (module docstring); ``last_reply`` keeps the text."""

    name = "llm"

    def __init__(self, config: Mapping | LlmSettings | None = None) -> None:
        self.settings = (
            config if isinstance(config, LlmSettings) else LlmSettings.from_mapping(config)
        )
        self.last_reply: str | None = None

    @property
    def unavailable_reason(self) -> str | None:
        s = self.settings
        if not s.base_url or not s.model:
            return "no LLM endpoint configured (set base_url and model in the llm composer config)"
        if s.api_key_env and not os.environ.get(s.api_key_env):
            return f"the environment variable {s.api_key_env} (api_key_env) is not set"
        return None

    @property
    def available(self) -> bool:
        return self.unavailable_reason is None

    def messages(self, instruction: str, graph: SceneGraph) -> list[dict]:
        user = f"Scene graph:\n{graph_context(graph)}\n\nMission: {instruction}"
        return [{"role": "system", "content": system_prompt()}, {"role": "user", "content": user}]

    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan:
        why = self.unavailable_reason
        if why is not None:
            raise ComposerUnavailable(f"the LLM composer is unavailable: {why}", "unavailable")
        self.last_reply = text = self._complete(self.messages(instruction, graph))
        plan = parse_reply(text, graph)
        return plan if plan.instruction else replace(plan, instruction=instruction)

    def _complete(self, messages: list[dict]) -> str:
        s = self.settings
        body = {
            "model": s.model,
            "messages": messages,
            "temperature": s.temperature,
            "max_tokens": s.max_tokens,
        }
        headers = {"Content-Type": "application/json"}
        if s.api_key_env:
            headers["Authorization"] = f"Bearer {os.environ[s.api_key_env]}"
        url = f"{s.base_url.rstrip('/')}/chat/completions"
        why = ""
        for _ in range(ATTEMPTS):
            req = urllib.request.Request(url, json.dumps(body).encode(), headers, method="POST")
            try:
                with urllib.request.urlopen(req, timeout=s.timeout_s) as resp:
                    raw = resp.read()
                break
            except urllib.error.HTTPError as exc:
                detail = exc.read()[:300].decode("utf-8", "replace")
                why = f"HTTP {exc.code} {exc.reason}: {detail}"
                if exc.code < 500:
                    raise LlmError(f"the LLM endpoint {url} answered {why}", "http") from None
            except (urllib.error.URLError, TimeoutError, ConnectionError) as exc:
                why = f"{type(exc).__name__}: {getattr(exc, 'reason', exc)}"
        else:
            raise LlmError(f"the LLM endpoint {url} failed {ATTEMPTS} times; last: {why}", "http")
        try:
            return json.loads(raw)["choices"][0]["message"]["content"]
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            text = raw[:300].decode("utf-8", "replace")
            raise LlmReplyError(
                f"the endpoint's answer is not a chat completion ({type(exc).__name__}: {exc}); "
                f"it began {text!r}",
                text,
            ) from None
