"""Language to plans (paper, Sec. VI-B): the relational resolver, mission plans, their
composers and the keyword grammar.

:mod:`.resolver` grounds a ``Query`` in the graph (``resolve_unique``: |C(Q)| = 1);
:mod:`.plan` holds the mission plans (milestones of Navigate / ExecuteVLA / Recover) and
their codec; :mod:`.lexicon` and :mod:`.grammar` the keyword grammar of the rule composer;
:mod:`.composer` the rule and fixed-plan composers; :mod:`.llm` the OpenAI-compatible LLM
composer's client.

It builds on :mod:`pipeline.scenegraph.graph` and tasks; it must not import navigation,
mission, MuJoCo or torch, and it makes no network call unless an LLM endpoint is configured.
"""
