"""The monolithic whole-task baseline's demonstrations (paper, Sec. VII): complete missions
flown by the expert system and recorded as one episode each (:mod:`.whole_task`).

Its data are written in the plan stage's format, so the render and export code of
:mod:`pipeline.sim` and :mod:`pipeline.data` read them unchanged.  It builds on the mission
executor of :mod:`pipeline.scenegraph` (which :mod:`pipeline.data` must not import, hence a
package of its own) and the runtime; it must not import eval, aggregate, train or
:mod:`pipeline.cli`.  The baseline's closed-loop trials are :mod:`pipeline.eval.monolithic`.
"""
