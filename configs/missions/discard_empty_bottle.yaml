# Fixed mission plan of the discard_empty_bottle family (pipeline/scenegraph/language/plan.py; paper
# Sec. VI-A, Eq. (5), and the "fixed LLM-generated task sequences" of Sec. VII-A/C): acquire the
# bottle, release it into the trash bin.
format: uam-mission-plan
version: 1
mission: discard_empty_bottle
instruction: throw the empty bottle into the trash bin
steps:
  - step: navigate
    target: &bottle {category: bottle, relations: [["on", table]]}
    purpose: grasp_bottle
  - step: execute_vla
    skill: grasp_bottle
    target: *bottle
    receptacle: null
    instruction: pick up the bottle
  - step: recover
    kind: retreat
    target: *bottle
  - step: navigate
    target: &bin {category: trash_bin}
    purpose: discard_bottle
  - step: execute_vla
    skill: discard_bottle
    target: *bottle
    receptacle: *bin
    instruction: throw the bottle into the trash bin
  - step: recover
    kind: retreat
    target: *bin
