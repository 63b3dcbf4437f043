# Fixed mission plan of the water_plant family (pipeline/scenegraph/language/plan.py; paper Sec. VI-A,
# Eq. (5), and the "fixed LLM-generated task sequences" of Sec. VII-A/C).  Targets are scene-graph
# queries (category, attributes, relations), never coordinates; the executor grounds each one
# before motion and keeps the binding while the bottle is carried.
format: uam-mission-plan
version: 1
mission: water_plant
instruction: water the plant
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
