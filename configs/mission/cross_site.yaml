# Cross-site mission scenes (paper, Sec. VII-A; schema: pipeline/config/schema.py MissionConfig):
# per family, the object to acquire at site A and its receptacles at site B in one room, with
# the preconstructed Scene Graph the runtime bundle carries.
families: [water_plant, water_then_discard, discard_empty_bottle, store_rect_block, store_fan_block]
seeds_per_family: 10  # the paper: 10 missions per family (Table I)
seed_base: 9000  # apart from the training (0..) and local-evaluation (7000..) scenes
