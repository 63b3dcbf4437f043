# Fixed mission plan of the water_then_discard family (pipeline/scenegraph/language/plan.py; paper
# Sec. VI-A, Eq. (5), and the "fixed LLM-generated task sequences" of Sec. VII-A/C): acquire the
# bottle, water the plant, release the bottle into the trash bin.
format: uam-mission-plan
version: 1
mission: water_then_discard
instruction: water the plant, then throw the bottle away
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
    target: &pot {category: plant_pot}
    purpose: water_plant
  - step: execute_vla
    skill: water_plant
    target: *bottle
    receptacle: *pot
    instruction: water the plant in the flower pot with the bottle
  - step: recover
    kind: retreat
    target: *pot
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
