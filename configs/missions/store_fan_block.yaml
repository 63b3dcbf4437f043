# Fixed mission plan of the store_fan_block family (pipeline/scenegraph/language/plan.py; paper
# Sec. VI-A, Eq. (5), and the "fixed LLM-generated task sequences" of Sec. VII-A/C): acquire the
# fan-shaped block, release it into the storage box.
format: uam-mission-plan
version: 1
mission: store_fan_block
instruction: put the fan-shaped block into the storage box
steps:
  - step: navigate
    target: &block {category: fan_block, relations: [["on", table]]}
    purpose: grasp_fan_block
  - step: execute_vla
    skill: grasp_fan_block
    target: *block
    receptacle: null
    instruction: pick up the fan-shaped block
  - step: recover
    kind: retreat
    target: *block
  - step: navigate
    target: &box {category: storage_box}
    purpose: store_block
  - step: execute_vla
    skill: store_block
    target: *block
    receptacle: *box
    instruction: put the fan-shaped block into the storage box
  - step: recover
    kind: retreat
    target: *box
